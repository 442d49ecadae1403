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
from .text_tokens import (BadToken, line_of_token, line_ranges, parse_floats, parse_ints, parse_line_block,
                          token_text, tokenize, write_rows)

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
