"""STL: a reader (binary and ASCII) that welds corners into an indexed mesh, and a binary writer.

STL stores every triangle's three corners separately. The reader welds corners whose
coordinates are equal (bit-identical, except that ``-0.0`` and ``0.0`` are one value), and
numbers the resulting vertices **in order of first appearance**: vertex 0 is corner 1 of
facet 1, then each corner not seen before, facet after facet, corner after corner. A
facet keeps its corner order, so its orientation is the file's. Nothing else is merged
(no tolerance), and the stored normals are ignored.

Binary or ASCII is decided by size: a file of exactly ``84 + 50 * n`` bytes, ``n`` being
the facet count in its header, is binary (even if it starts with ``solid``); any other file
must be ASCII (start with ``solid``). Binary STL holds float32 coordinates: the writer
rounds float64 vertices to float32, so a round trip is exact only for float32-representable
vertices.
"""

import numpy as np

from .errors import MeshError
from .raw_mesh import RawMesh, StlNumbering, first_index
from .text_tokens import BadToken, keyword_is, line_of_token, parse_floats, token_text, tokenize

__all__ = ["read_stl", "write_stl", "weld_corners"]

_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attr", "<u2")])
_HEADER = b"binary STL written by bclss".ljust(80, b" ")


def weld_corners(C):
    """Merge equal corners.

    Parameters
    ----------
    C : (k,3) float32 or float64 array
        Corner coordinates, all finite.

    Returns
    -------
    V : (n,3) float64 array
        Distinct corners in order of first appearance.
    index : (k,) int64 array
        ``V[index] == C``.
    first : (n,) int64 array
        Corner where each vertex first appears.

    Notes
    -----
    Corners are grouped by sorting a 64-bit hash of their bit patterns; every group is
    then checked bit for bit, and a hash collision (never seen, but possible) falls back
    to an exact lexicographic sort.
    """
    C = np.ascontiguousarray(C + C.dtype.type(0))  # -0.0 + 0.0 == +0.0
    bits = C.view(np.uint32 if C.dtype == np.float32 else np.uint64).astype(np.uint64)
    h = bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    h ^= bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F) + (h >> np.uint64(29))
    h ^= bits[:, 2] * np.uint64(0x165667B19E3779F9) + (h >> np.uint64(31))
    order = np.argsort(h)
    sh = h[order]
    new = np.ones(order.size, dtype=bool)
    new[1:] = sh[1:] != sh[:-1]
    same = ~new[1:]
    if (bits[order[1:][same]] != bits[order[:-1][same]]).any():  # pragma: no cover - collision
        order = np.lexsort(bits.T[::-1])
        s = bits[order]
        new[1:] = (s[1:] != s[:-1]).any(axis=1)
    starts = np.flatnonzero(new)
    group = np.cumsum(new) - 1
    first_of_group = np.minimum.reduceat(order, starts)
    by_first = np.argsort(first_of_group)
    rank = np.empty(starts.size, dtype=np.int64)
    rank[by_first] = np.arange(starts.size)
    index = np.empty(order.size, dtype=np.int64)
    index[order] = rank[group]
    first = first_of_group[by_first]
    return C[first].astype(np.float64), index, first


def read_stl(path, data, triangulate=False):
    """Read a binary or ASCII STL file into an indexed mesh (see the module notes).

    Parameters
    ----------
    path : str
        For messages.
    data : bytes
    triangulate : bool
        Unused (STL facets are triangles); accepted for a uniform reader signature.

    Returns
    -------
    raw : RawMesh
        ``file_ids`` holds the corner ``3 * facet + corner`` where each vertex first
        appears; facets are named 1-based.

    Raises
    ------
    MeshError
        Neither a binary STL of matching size nor ASCII STL; no facets; an ASCII facet
        without exactly 3 vertices; an unreadable number; a NaN or infinite coordinate.
    """
    size = len(data)
    n = int(np.frombuffer(data, "<u4", 1, 80)[0]) if size >= 84 else -1
    if n >= 0 and size == 84 + 50 * n:
        if n == 0:
            raise MeshError(f"{path}: binary STL with 0 facets: no surface")
        C = np.frombuffer(data, _RECORD, n, 84)["corners"].reshape(-1, 3)
        face_lines = None
    elif data.lstrip()[:5].lower() == b"solid" and b"\x00" not in data:
        C, face_lines = _read_ascii(path, data)
    elif data.lstrip()[:5].lower() == b"solid":
        raise MeshError(f"{path}: starts with 'solid' but holds binary data; as binary STL its header "
                        f"declares {n} facets ({84 + 50 * n} bytes), the file has {size} bytes")
    elif size < 84:
        raise MeshError(f"{path}: not an STL file ({size} bytes: too short for binary STL, and it does "
                        f"not start with 'solid')")
    else:
        raise MeshError(f"{path}: not a valid STL file: as binary STL its header declares {n} facets "
                        f"({84 + 50 * n} bytes) but the file has {size} bytes (truncated?), and it does "
                        f"not start with 'solid' as ASCII STL does")
    finite = np.isfinite(C).all(axis=1)
    if not finite.all():
        c = first_index(~finite)
        where = f"; line of the facet {int(face_lines[c // 3])}" if face_lines is not None else ""
        raise MeshError(f"{path}: facet {c // 3 + 1} (1-based{where}) has a NaN or infinite "
                        f"coordinate in corner {c % 3 + 1}", face=c // 3)
    V, index, first = weld_corners(C)
    numbering = StlNumbering(V, first, face_lines, C.dtype.type)
    return RawMesh(V, index.reshape(-1, 3), None, 0, numbering, first)


def _read_ascii(path, data):
    tok = tokenize(data, comments=None)
    every = np.arange(tok.start.size)
    facet = np.flatnonzero(keyword_is(tok, every, b"facet"))
    if facet.size == 0:
        raise MeshError(f"{path}: ASCII STL without any 'facet': no surface")
    ends = int(keyword_is(tok, every, b"endfacet").sum())
    vertex = np.flatnonzero(keyword_is(tok, every, b"vertex"))
    owner = np.searchsorted(facet, vertex) - 1
    if vertex.size and owner[0] < 0:
        raise MeshError(f"{path}: line {line_of_token(tok, vertex[0])}: 'vertex' outside any facet")
    per = np.bincount(owner, minlength=facet.size) if vertex.size else np.zeros(facet.size, np.int64)
    face_lines = _lines_of(tok, facet)
    if (per != 3).any():
        j = first_index(per != 3)
        raise MeshError(f"{path}: facet {j + 1} (1-based; line {int(face_lines[j])}) has {int(per[j])} "
                        f"vertices; an STL facet has 3", face=j)
    if ends != facet.size:
        raise MeshError(f"{path}: ASCII STL is truncated or malformed: {facet.size} facets begun, "
                        f"{ends} ended ('endfacet')")
    if vertex[-1] + 3 >= tok.start.size:
        raise MeshError(f"{path}: ASCII STL ends inside the last vertex")
    try:
        C = parse_floats(tok, (vertex[:, None] + np.arange(1, 4)).ravel(), "a vertex coordinate")
    except BadToken as exc:
        raise MeshError(f"{path}: line {line_of_token(tok, exc.index)}: cannot read "
                        f"{token_text(tok, exc.index)!r} as a vertex coordinate") from None
    return C.reshape(-1, 3), face_lines


def _lines_of(tok, index):
    """1-based line number of each token of ``index``."""
    return tok.line_no[np.searchsorted(tok.line_first, index, side="right") - 1]  # lazy LineNumbers


def write_stl(fh, V, F, chunk=1 << 20):
    """Write a binary STL (float32 corners, unit facet normals, attribute 0).

    Parameters
    ----------
    fh : binary file object
    V : (n,3) float64 array
        Rounded to float32.
    F : (m,3) int64 array
        ``m < 2**32``.
    """
    m = F.shape[0]
    if m >= 2**32:
        raise MeshError(f"STL: {m} facets do not fit the format's 32-bit facet count")
    fh.write(_HEADER + np.uint32(m).tobytes())
    for lo in range(0, m, chunk):
        T = V[F[lo:lo + chunk]]  # (k,3,3) float64
        N = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        length = np.linalg.norm(N, axis=1)
        N /= np.where(length > 0, length, 1.0)[:, None]
        block = np.zeros(T.shape[0], dtype=_RECORD)
        block["normal"] = N
        block["corners"] = T
        fh.write(block.data)
