"""Wavefront OBJ: a vectorised reader of the position topology, and a writer.

Reading keeps what defines the surface and nothing else: the ``v`` lines (the first three
numbers; a ``w`` or per-vertex colours after them are ignored) and the *position* index of
each ``f`` entry (``f 1 2 3``, ``f 1/4 2/5 3/6``, ``f 1//7 ...``, ``f 1/4/7 ...``). Indices
are 1-based; a negative one counts back from the last vertex read before its line. Texture
(``vt``) and normal (``vn``) indices are ignored, so a textured closed model stays closed:
vertices are never split at UV seams. ``vt``, ``vn``, ``vp``, ``g``, ``o``, ``s``,
``usemtl``, ``mtllib``, ``l``, ``p``, other statements and ``#`` comments (whole-line or
after a statement) are skipped; a backslash at the end of a line continues it; LF, CRLF and
CR line ends and a UTF-8 byte-order mark are accepted.

The reader works on the whole file with numpy (:mod:`~bclss_runtime.text_tokens`); there
is no Python loop over lines. Errors name the line and the face or vertex in the file's
1-based numbering.
"""

import numpy as np

from .errors import MeshError
from .raw_mesh import FileNumbering, RawMesh, faces_from_polygons, first_index
from .text_tokens import (PLAIN_FLOAT_BYTES, PLAIN_INT_BYTES, BadToken, LineNumbers, line_of_token,
                          line_ranges, parse_floats, parse_ints, parse_line_block, token_text, tokenize,
                          write_rows)

__all__ = ["read_obj", "write_obj"]

_V, _F = ord("v"), ord("f")


def _bad_token(path, tokens, exc, what):
    return MeshError(f"{path}: line {line_of_token(tokens, exc.index)}: cannot read "
                     f"{token_text(tokens, exc.index)!r} as {what}")


def read_obj(path, data, triangulate=False):
    """Read the position topology of an OBJ file.

    Parameters
    ----------
    path : str
        For messages.
    data : bytes
        The file contents.
    triangulate : bool
        Fan-triangulate polygons (else a polygon is an error).

    Returns
    -------
    raw : RawMesh
        ``numbering`` is 1-based with the line of each ``v`` and ``f`` statement.

    Raises
    ------
    MeshError
        Binary data, no ``v`` or no ``f`` statements, a ``v`` with fewer than three
        numbers, an unreadable number or index, index 0, an index outside the vertices, a
        face with fewer than 3 vertices, a polygon without ``triangulate``.
    """
    if b"\x00" in data:
        raise MeshError(f"{path}: not a text OBJ file (it contains NUL bytes: binary, or UTF-16 text)")
    if data.startswith(b"\xef\xbb\xbf"):
        data = b"   " + data[3:]
    raw = _read_plain(path, data, triangulate)
    if raw is not None:
        return raw
    tok = tokenize(data, comments=b"#", continuation=True)
    first = tok.line_first
    kw = tok.buf[tok.start[first]]
    single = tok.buf[tok.start[first] + 1] <= 32  # one-letter statement
    n_args = tok.line_stop - first - 1
    vlines = np.flatnonzero(single & (kw == _V))
    flines = np.flatnonzero(single & (kw == _F))
    if vlines.size == 0:
        raise MeshError(f"{path}: no vertices (no 'v' statements): not an OBJ mesh")
    if flines.size == 0:
        raise MeshError(f"{path}: no faces (no 'f' statements; {vlines.size} vertices): "
                        f"not a surface mesh")
    numbering = FileNumbering(1, tok.line_no[vlines], tok.line_no[flines])
    few = n_args[vlines] < 3
    if few.any():
        i = first_index(few)
        raise MeshError(f"{path}: line {tok.line_no[int(vlines[i])]}: vertex {i + 1} has "
                        f"{int(n_args[vlines[i]])} coordinates, needs 3", vertex=i)
    vfirst = first[vlines]
    V = None
    if (n_args[vlines] == 3).all():  # the usual block of 'v x y z' lines: one C pass
        V = parse_line_block(tok, vlines, 3 * vlines.size, np.float64)
    if V is None:
        try:
            V = parse_floats(tok, (vfirst[:, None] + np.arange(1, 4)).ravel(), "a vertex coordinate")
        except BadToken as exc:
            raise _bad_token(path, tok, exc, "a vertex coordinate") from None
    V = V.reshape(-1, 3)
    n = V.shape[0]

    counts = n_args[flines]
    ffirst = first[flines]

    def refs_tok():  # the index tokens, when the general path or a message needs them
        return line_ranges(ffirst + 1, counts)

    R = parse_line_block(tok, flines, int(counts.sum()), np.int64)  # 'f a b c' lines, no '/'
    if R is None:
        try:
            R = parse_ints(tok, refs_tok(), "a vertex index", stop_at_slash=b"/" in data)
        except BadToken as exc:
            raise _bad_token(path, tok, exc, "a vertex index (the number before any '/')") from None
    face_of_ref = None
    if (R <= 0).any():
        zero = R == 0
        if zero.any():
            j = _face_of(counts, first_index(zero))
            raise MeshError(f"{path}: {numbering.face(j)}: vertex index 0 is invalid "
                            f"(OBJ counts vertices from 1)", face=j)
        neg = R < 0
        face_of_ref = np.repeat(np.arange(counts.size), counts)
        before = np.searchsorted(vfirst, ffirst)[face_of_ref[neg]]  # v lines above the face
        R = R - 1
        R[neg] = before + R[neg] + 1
        bad = np.zeros(R.size, dtype=bool)
        bad[neg] = R[neg] < 0
        if bad.any():
            k = first_index(bad)
            j = int(face_of_ref[k])
            raise MeshError(
                f"{path}: {numbering.face(j)}: relative vertex index {token_text(tok, refs_tok()[k])!r} "
                f"reaches before the first vertex (only {int(before[np.flatnonzero(neg) == k][0])} "
                f"vertices precede the line)", face=j)
    else:
        R = R - 1
    over = R >= n
    if over.any():
        k = first_index(over)
        j = _face_of(counts, k)
        raise MeshError(
            f"{path}: {numbering.face(j)} refers to vertex {int(R[k]) + 1} (1-based, as in the "
            f"file), but the file has only {n} vertices ({int(over.sum())} out-of-range references in all)", face=j)
    F, tri_face, n_tri = faces_from_polygons(path, R, counts, numbering, triangulate)
    return RawMesh(V, F, tri_face, n_tri, numbering)


_SPACE, _ZERO = 32, 48


def _read_plain(path, data, triangulate):
    """The common plain layout, read line by line without tokenising the file, or None.

    Plain: no backslash, ``\n`` line ends, every line starting at its first column, the
    ``v`` lines one run of ``v x y z`` (plain decimals), the ``f`` lines one run of ``f i j
    k ...`` (positive integers, no ``/``); any other line (``vt``, ``#``, ``g``, ...) only
    outside those runs. Each run's bytes are copied with the keywords blanked (``v``) or
    made ``0`` (``f``: a marker no OBJ index can be, so the zeros give each face's count)
    and parsed in one ``np.fromstring`` call; the ``v`` lines' token counts come from the
    whitespace transitions of the copy. Anything else returns None and
    :func:`read_obj` reads the file the general way (which names what is wrong).
    """
    if b"\\" in data or b"\n" not in data:
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    nl = np.flatnonzero(buf == 10)
    starts = np.concatenate([[0], nl + 1])
    ends = np.append(nl, buf.size)  # one past each line's last byte
    if starts[-1] == buf.size:  # the file ends with a newline
        starts, ends = starts[:-1], ends[:-1]
    first = buf[starts]
    second = buf[np.minimum(starts + 1, buf.size - 1)]
    second[ends - starts < 2] = 10
    if ((first == _SPACE) | (first == 9)).any():
        return None  # a line indented: the general path
    kw_v, kw_f = first == _V, first == _F
    if ((kw_v | kw_f) & (second <= 32) & (second != _SPACE)).any():
        return None  # 'v' / 'f' followed by a tab, or alone on its line
    vl = np.flatnonzero(kw_v & (second == _SPACE))
    fl = np.flatnonzero(kw_f & (second == _SPACE))
    if (vl.size == 0 or fl.size == 0 or vl[-1] - vl[0] + 1 != vl.size
            or fl[-1] - fl[0] + 1 != fl.size):
        return None
    a, b = int(starts[vl[0]]), int(ends[vl[-1]])
    block = buf[a:b].copy()
    block[starts[vl] - a] = _SPACE
    text = block.tobytes()
    if text.translate(None, PLAIN_FLOAT_BYTES):
        return None
    ws = block <= 32
    tok = np.flatnonzero(ws[:-1] > ws[1:])  # before each token (every line begins with a blank)
    del block, ws
    line = starts[vl] - a
    if tok.size != 3 * vl.size or (tok[0::3] < line).any() or (tok[2::3] >= np.append(line[1:], b - a)).any():
        return None  # not three numbers on every line (w, colours, too few)
    del tok
    try:
        V = np.fromstring(text, dtype=np.float64, sep=" ")
    except ValueError:
        return None
    if V.size != 3 * vl.size:
        return None
    a, b = int(starts[fl[0]]), int(ends[fl[-1]])
    block = buf[a:b].copy()
    block[starts[fl] - a] = _ZERO
    text = block.tobytes()
    del block
    if text.translate(None, PLAIN_INT_BYTES):
        return None
    try:
        R = np.fromstring(text, dtype=np.int64, sep=" ")
    except ValueError:
        return None
    marks = np.flatnonzero(R == 0)
    n = vl.size
    if marks.size != fl.size or marks.size == 0 or marks[0] != 0:
        return None  # an index 0 of the file's own: the general path says so
    counts = np.diff(np.append(marks, R.size)) - 1
    keep = np.ones(R.size, dtype=bool)
    keep[marks] = False
    R = R[keep]
    if R.size and (int(R.min()) < 0 or int(R.max()) > n):
        return None  # relative or out-of-range indices: the general path
    R -= 1
    numbering = FileNumbering(1, LineNumbers(nl, starts[vl]), LineNumbers(nl, starts[fl]))
    F, tri_face, n_tri = faces_from_polygons(path, R, counts, numbering, triangulate)
    return RawMesh(V.reshape(-1, 3), F, tri_face, n_tri, numbering)


def _face_of(counts, k):
    """Face holding flat reference ``k``."""
    return int(np.searchsorted(np.cumsum(counts), k, side="right"))


def write_obj(fh, V, F):
    """Write ``v`` and ``f`` statements (1-based) to a binary file object.

    Parameters
    ----------
    fh : binary file object
    V : (n,3) float64 array
        Written with Python's shortest round-trip representation (``repr``), so reading
        the file back gives the same float64 values bit for bit.
    F : (m,3) int64 array
        0-based; written 1-based.
    """
    fh.write(f"# {V.shape[0]} vertices, {F.shape[0]} faces\n".encode("ascii"))
    write_rows(fh, "v %r %r %r\n", V)
    write_rows(fh, "f %d %d %d\n", F, offset=1)
