"""PLY (Stanford polygon file): a vectorised reader (ASCII and binary, both byte orders) and a
binary little-endian writer.

The reader takes ``x, y, z`` of the ``vertex`` element (any numeric type; other vertex
properties such as normals, colours or texture coordinates are skipped) and the vertex
list of the ``face`` element (``vertex_indices`` or ``vertex_index``; other face
properties are skipped). Other elements (edges, materials, ...) are read past and
ignored. Binary records are decoded with structured numpy dtypes: a face element whose
faces all have the same number of vertices is one ``frombuffer`` call; faces of mixed
sizes are read in runs of equal size (one call per run). ASCII records are tokenised with
:mod:`~bclss_runtime.text_tokens`, one record per line as PLY writers put them.

Vertex and face numbers in messages are 0-based, as in the file's face lists.
"""

import numpy as np

from .errors import MeshError
from .raw_mesh import FileNumbering, RawMesh, faces_from_polygons, first_index
from .text_tokens import BadToken, line_of_token, line_ranges, parse_floats, parse_ints, token_text, tokenize

__all__ = ["read_ply", "write_ply"]

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_FACE_LISTS = ("vertex_indices", "vertex_index")
_MAX_HEADER = 1 << 20


class _Element:
    def __init__(self, name, count):
        self.name, self.count = name, count
        self.props = []  # (name, type) or (name, (count type, item type))

    @property
    def has_lists(self):
        return any(isinstance(t, tuple) for _, t in self.props)


def _parse_header(path, data):
    """Returns (format, elements, offset of the body)."""
    if not data.startswith(b"ply"):
        raise MeshError(f"{path}: not a PLY file (does not start with 'ply')")
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if end < 0:
        raise MeshError(f"{path}: cannot read as PLY: no 'end_header' line (truncated or not PLY)")
    body = data.find(b"\n", end)
    if body < 0:
        raise MeshError(f"{path}: cannot read as PLY: file ends after 'end_header'")
    fmt, elements = None, []
    for no, raw in enumerate(data[:end].split(b"\n")[1:], start=2):
        words = raw.decode("latin-1").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
                if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                    raise ValueError(f"unknown format {fmt!r}")
            elif words[0] == "element":
                elements.append(_Element(words[1], int(words[2])))
                if elements[-1].count < 0:
                    raise ValueError("negative element count")
            elif words[0] == "property":
                if not elements:
                    raise ValueError("property before any element")
                if words[1] == "list":
                    t = (_TYPES[words[2]], _TYPES[words[3]])
                    if t[0][0] == "f":
                        raise ValueError("list count type must be an integer type")
                    elements[-1].props.append((words[4], t))
                else:
                    elements[-1].props.append((words[2], _TYPES[words[1]]))
            # any other line is taken as a comment (some writers omit the keyword)
        except (IndexError, KeyError, ValueError) as exc:
            why = f"unknown type {exc}" if isinstance(exc, KeyError) else (str(exc) or "incomplete line")
            raise MeshError(f"{path}: PLY header line {no}: {why}: {raw.decode('latin-1').strip()!r}") from None
    if fmt is None:
        raise MeshError(f"{path}: PLY header has no 'format' line")
    return fmt, elements, body + 1


def read_ply(path, data, triangulate=False):
    """Read vertices and faces of a PLY file.

    Parameters
    ----------
    path : str
        For messages.
    data : bytes
    triangulate : bool
        Fan-triangulate polygons (else a polygon is an error).

    Returns
    -------
    raw : RawMesh
        0-based numbering (ASCII: with line numbers).

    Raises
    ------
    MeshError
        Malformed header, no vertex element with ``x, y, z``, no face element with a
        vertex list, truncated or overlong data, an index outside the vertices, a face
        with fewer than 3 vertices, a polygon without ``triangulate``.
    """
    fmt, elements, offset = _parse_header(path, data)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise MeshError(f"{path}: PLY file has no 'vertex' element")
    vert = elements[names.index("vertex")]
    missing = {"x", "y", "z"} - {p for p, t in vert.props if not isinstance(t, tuple)}
    if missing:
        raise MeshError(f"{path}: PLY 'vertex' element lacks propert{'ies' if len(missing) > 1 else 'y'} "
                        f"{', '.join(sorted(missing))}")
    if "face" not in names:
        raise MeshError(f"{path}: PLY file has no 'face' element: not a surface mesh ({vert.count} vertices)")
    face = elements[names.index("face")]
    lists = [p for p, t in face.props if isinstance(t, tuple) and p in _FACE_LISTS]
    if not lists:
        raise MeshError(f"{path}: PLY 'face' element has no 'vertex_indices' list")
    if dict(face.props)[lists[0]][1][0] == "f":
        raise MeshError(f"{path}: PLY face list {lists[0]!r} has a floating-point type; vertex indices "
                        f"must be integers")
    if vert.has_lists:
        raise MeshError(f"{path}: PLY 'vertex' element with list properties is not supported")
    if vert.count == 0 or face.count == 0:
        raise MeshError(f"{path}: PLY file has {vert.count} vertices and {face.count} faces: no surface")
    reader = _read_ascii if fmt == "ascii" else _read_binary
    V, refs, counts, vlines, flines = reader(path, data, offset, elements, fmt, lists[0])
    numbering = FileNumbering(0, vlines, flines)
    n = V.shape[0]
    bad = (refs < 0) | (refs >= n)
    if bad.any():
        k = first_index(bad)
        j = int(np.searchsorted(np.cumsum(counts), k, side="right"))
        raise MeshError(f"{path}: {numbering.face(j)} refers to vertex {int(refs[k])}, outside "
                        f"[0, {n}) ({int(bad.sum())} out-of-range references in all)", face=j)
    F, tri_face, n_tri = faces_from_polygons(path, refs, counts, numbering, triangulate)
    return RawMesh(V, F, tri_face, n_tri, numbering)


def _read_binary(path, data, offset, elements, fmt, list_name):
    order = "<" if fmt == "binary_little_endian" else ">"
    out = {}
    for el in elements:
        if not el.has_lists:
            dtype = np.dtype([(p, order + t) for p, t in el.props])
            need = dtype.itemsize * el.count
            if offset + need > len(data):
                raise _truncated(path, el, len(data), offset + need)
            out[el.name] = np.frombuffer(data, dtype, el.count, offset)
            offset += need
        else:
            out[el.name], offset = _binary_list_element(path, data, offset, el, order, list_name)
        if "vertex" in out and "face" in out:
            break
    if "vertex" not in out or "face" not in out:  # pragma: no cover - both are required above
        raise MeshError(f"{path}: PLY data lacks the vertex or face element")
    v = out["vertex"]
    V = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    refs, counts = out["face"]
    return V, refs, counts, None, None


def _truncated(path, el, size, need):
    return MeshError(f"{path}: PLY data is truncated in element {el.name!r} ({el.count} records): "
                     f"the file has {size} bytes, at least {need} are needed")


def _layout(el, order, counts):
    """Structured dtype of one record whose lists have the given lengths."""
    fields, k = [], 0
    for p, t in el.props:
        if isinstance(t, tuple):
            fields.append((f"n_{p}", order + t[0]))
            if counts[k]:
                fields.append((p, order + t[1], (int(counts[k]),)))
            k += 1
        else:
            fields.append((p, order + t))
    return np.dtype(fields)


def _binary_list_element(path, data, offset, el, order, list_name):
    """Read an element with list properties in runs of records of equal list lengths.

    Returns ((refs, counts) for the face list, or None for other elements), new offset.
    """
    lists = [p for p, t in el.props if isinstance(t, tuple)]
    want = el.name == "face"
    refs, counts, done, run = [], [], 0, el.count  # first try: all records alike
    size = len(data)
    while done < el.count:
        lens, pos = [], offset  # list lengths of the record at ``offset``
        for p, t in el.props:
            if isinstance(t, tuple):
                w = np.dtype(t[0]).itemsize
                if pos + w > size:
                    raise _truncated(path, el, size, pos + w)
                c = int(np.frombuffer(data, order + t[0], 1, pos)[0])
                if c < 0:
                    raise MeshError(f"{path}: PLY element {el.name!r} record {done}: negative list length {c}")
                lens.append(c)
                pos += w + c * np.dtype(t[1]).itemsize
            else:
                pos += np.dtype(t).itemsize
        dtype = _layout(el, order, lens)
        k = min(run, el.count - done, (size - offset) // dtype.itemsize)
        if k == 0:
            raise _truncated(path, el, size, offset + dtype.itemsize)
        block = np.frombuffer(data, dtype, k, offset)
        same = np.ones(k, dtype=bool)
        for p, c in zip(lists, lens):
            same &= block[f"n_{p}"] == c
        k = k if same.all() else first_index(~same)
        if want:
            c = lens[lists.index(list_name)]
            counts.append(np.full(k, c, dtype=np.int64))
            refs.append(block[list_name][:k].reshape(-1).astype(np.int64) if c else np.zeros(0, np.int64))
        offset += k * dtype.itemsize
        done += k
        run = run * 4 if k == run else max(k, 16)  # grow on long runs
    if not want:
        return None, offset
    return (np.concatenate(refs), np.concatenate(counts)), offset


def _read_ascii(path, data, offset, elements, fmt, list_name):
    tok = tokenize(data[offset:], comments=None)
    header_lines = data[:offset].count(b"\n")
    line = 0  # next record's line (index into tok.line_first)
    n_lines = tok.line_first.size
    V = refs = counts = vlines = flines = None
    for el in elements:
        if line + el.count > n_lines:
            raise MeshError(f"{path}: PLY data is truncated: element {el.name!r} needs {el.count} lines, "
                            f"{n_lines - line} are left")
        rows = slice(line, line + el.count)
        first, stop = tok.line_first[rows], tok.line_stop[rows]
        lines = tok.line_no[rows] + header_lines
        if el.name == "vertex":
            short = (stop - first) != len(el.props)
            if short.any():
                i = first_index(short)
                raise MeshError(f"{path}: line {int(lines[i])}: vertex {i} has {int(stop[i] - first[i])} "
                                f"values, the header declares {len(el.props)}", vertex=i)
            pos = [p for p, _ in el.props]
            idx = first[:, None] + np.array([pos.index("x"), pos.index("y"), pos.index("z")])
            try:
                V = parse_floats(tok, idx.ravel(), "a vertex coordinate").reshape(-1, 3)
            except BadToken as exc:
                raise _bad(path, tok, exc, header_lines) from None
            vlines = lines
        elif el.name == "face":
            refs, counts = _ascii_face_list(path, tok, el, first, stop, lines, list_name, header_lines)
            flines = lines
        line += el.count
        if V is not None and refs is not None:
            break
    return V, refs, counts, vlines, flines


def _bad(path, tok, exc, header_lines):
    return MeshError(f"{path}: line {line_of_token(tok, exc.index) + header_lines}: cannot read "
                     f"{token_text(tok, exc.index)!r} as {exc.what}")


def _ascii_face_list(path, tok, el, first, stop, lines, list_name, header_lines):
    """Face lists of an ASCII face element, one record per line."""
    pos = first.copy()  # token index of the next property of each record
    refs = counts = None
    for p, t in el.props:
        if isinstance(t, tuple):
            over = pos >= stop
            if over.any():
                pos[over] = stop[over] + 1  # reported below as a length mismatch
                break
            try:
                c = parse_ints(tok, pos, "a list length")
            except BadToken as exc:
                raise _bad(path, tok, exc, header_lines) from None
            if (c < 0).any():
                j = first_index(c < 0)
                raise MeshError(f"{path}: line {int(lines[j])}: face {j}: negative list length {int(c[j])}",
                                face=j)
            if p == list_name:
                counts = c
                items = line_ranges(pos + 1, np.clip(stop - pos - 1, 0, c))
                if items.size == int(c.sum()):
                    try:
                        refs = parse_ints(tok, items, "a vertex index")
                    except BadToken as exc:
                        raise _bad(path, tok, exc, header_lines) from None
            pos = pos + 1 + c
        else:
            pos = pos + 1
    wrong = pos != stop
    if refs is None or wrong.any():
        j = first_index(wrong) if wrong.any() else 0
        raise MeshError(f"{path}: line {int(lines[j])}: face {j} has {int(stop[j] - first[j])} values, "
                        f"which does not match its list length and the header", face=j)
    return refs, counts


def write_ply(fh, V, F, chunk=1 << 20):
    """Write a binary little-endian PLY: float64 ``x, y, z``; uchar/int32 ``vertex_indices``.

    Parameters
    ----------
    fh : binary file object
    V : (n,3) float64 array
        Written exactly (float64).
    F : (m,3) int64 array
        0-based, ``n < 2**31``.
    """
    n, m = V.shape[0], F.shape[0]
    if n >= 2**31:
        raise MeshError(f"PLY: {n} vertices do not fit the int32 vertex_indices of this writer")
    fh.write((f"ply\nformat binary_little_endian 1.0\ncomment written by bclss\n"
              f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {m}\nproperty list uchar int vertex_indices\nend_header\n").encode("ascii"))
    fh.write(np.ascontiguousarray(V, dtype="<f8").data)  # no copy for float64 input
    rec = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
    for lo in range(0, m, chunk):
        part = F[lo:lo + chunk]
        block = np.empty(part.shape[0], dtype=rec)
        block["n"] = 3
        block["v"] = part
        fh.write(block.data)
