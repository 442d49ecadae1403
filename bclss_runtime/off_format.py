"""OFF (Object File Format): a vectorised reader and a writer.

Layout read: an ``OFF`` keyword line (also ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF`` and the
like, whose extra per-vertex values are skipped), the counts ``n_vertices n_faces
[n_edges]`` (on the keyword line or the next one), then one vertex per line (the first
three numbers) and one face per line (``k i1 ... ik``, then optional colour values, which
are skipped). ``#`` starts a comment. Indices are 0-based; messages name vertices and
faces 0-based, with their line numbers. Binary OFF and 4-D / n-D variants are refused.
"""

import re

import numpy as np

from .errors import MeshError
from .raw_mesh import FileNumbering, RawMesh, faces_from_polygons, first_index
from .text_tokens import (BadToken, line_of_token, line_ranges, parse_floats, parse_ints, token_text,
                          tokenize, write_rows)

__all__ = ["read_off", "write_off"]

_KEYWORD = re.compile(rb"^(ST)?C?N?(4?n?)OFF$")


def _bad(path, tok, exc):
    return MeshError(f"{path}: line {line_of_token(tok, exc.index)}: cannot read "
                     f"{token_text(tok, exc.index)!r} as {exc.what}")


def read_off(path, data, triangulate=False):
    """Read an ASCII OFF file.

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
        0-based numbering with line numbers.

    Raises
    ------
    MeshError
        No ``OFF`` keyword, binary or n-D OFF, bad counts, fewer lines than the counts
        declare, a vertex line with fewer than 3 numbers, an unreadable number, an index
        outside the vertices, a face line shorter than its vertex count, a face with fewer
        than 3 vertices, a polygon without ``triangulate``.
    """
    if b"\x00" in data:
        raise MeshError(f"{path}: not a text OFF file (it contains NUL bytes; binary OFF is not supported)")
    tok = tokenize(data, comments=b"#")
    if tok.line_first.size == 0:
        raise MeshError(f"{path}: no OFF data (only blank lines or comments)")
    first, stop = tok.line_first, tok.line_stop
    keyword = token_text(tok, first[0])
    m = _KEYWORD.match(keyword.encode())
    if m is None:
        raise MeshError(f"{path}: not an OFF file (it starts with {keyword!r}, not 'OFF')")
    if m.group(2):
        raise MeshError(f"{path}: {keyword} (4-D or n-D OFF) is not supported")
    if stop[0] > first[0] + 1 and token_text(tok, first[0] + 1).upper() == "BINARY":
        raise MeshError(f"{path}: binary OFF is not supported")
    if stop[0] > first[0] + 1:  # counts on the keyword line
        count_tok, line = np.arange(first[0] + 1, stop[0]), 1
    elif first.size > 1:
        count_tok, line = np.arange(first[1], stop[1]), 2
    else:
        raise MeshError(f"{path}: OFF file ends before the vertex and face counts")
    count_line = int(tok.line_no[line - 1])
    if count_tok.size not in (2, 3):
        raise MeshError(f"{path}: line {count_line}: expected 'n_vertices n_faces n_edges', "
                        f"found {count_tok.size} values")
    try:
        counts_decl = parse_ints(tok, count_tok, "a count")
    except BadToken as exc:
        raise _bad(path, tok, exc) from None
    nv, nf = (int(c) for c in counts_decl[:2])
    if nv <= 0 or nf <= 0:
        raise MeshError(f"{path}: line {count_line}: {nv} vertices and {nf} faces: no surface")
    left = first.size - line
    if nv + nf > left:
        raise MeshError(f"{path}: line {count_line} declares {nv} vertices and {nf} faces "
                        f"({nv + nf} lines), but only {left} lines follow: truncated file or wrong counts")
    vrows = slice(line, line + nv)
    frows = slice(line + nv, line + nv + nf)
    numbering = FileNumbering(0, tok.line_no[vrows], tok.line_no[frows])
    vfirst, vstop = first[vrows], stop[vrows]
    few = (vstop - vfirst) < 3
    if few.any():
        i = first_index(few)
        raise MeshError(f"{path}: line {int(numbering.vertex_lines[i])}: vertex {i} has "
                        f"{int(vstop[i] - vfirst[i])} coordinates, needs 3", vertex=i)
    try:
        V = parse_floats(tok, (vfirst[:, None] + np.arange(3)).ravel(), "a vertex coordinate")
    except BadToken as exc:
        raise _bad(path, tok, exc) from None
    V = V.reshape(-1, 3)
    ffirst, fstop = first[frows], stop[frows]
    try:
        counts = parse_ints(tok, ffirst, "a face's vertex count")
    except BadToken as exc:
        raise _bad(path, tok, exc) from None
    short = (fstop - ffirst - 1) < counts
    if short.any() or (counts < 0).any():
        j = first_index(short | (counts < 0))
        raise MeshError(f"{path}: {numbering.face(j)} declares {int(counts[j])} vertices but lists "
                        f"{int(fstop[j] - ffirst[j] - 1)}", face=j)
    try:
        refs = parse_ints(tok, line_ranges(ffirst + 1, counts), "a vertex index")
    except BadToken as exc:
        raise _bad(path, tok, exc) from None
    bad = (refs < 0) | (refs >= nv)
    if bad.any():
        k = first_index(bad)
        j = int(np.searchsorted(np.cumsum(counts), k, side="right"))
        raise MeshError(f"{path}: {numbering.face(j)} refers to vertex {int(refs[k])}, outside "
                        f"[0, {nv}) ({int(bad.sum())} out-of-range references in all)", face=j)
    F, tri_face, n_tri = faces_from_polygons(path, refs, counts, numbering, triangulate)
    return RawMesh(V, F, tri_face, n_tri, numbering)


def write_off(fh, V, F):
    """Write an ASCII OFF file (0-based; floats as Python's round-trip ``repr``).

    Parameters
    ----------
    fh : binary file object
    V : (n,3) float64 array
    F : (m,3) int64 array
    """
    fh.write(f"OFF\n{V.shape[0]} {F.shape[0]} 0\n".encode("ascii"))
    write_rows(fh, "%r %r %r\n", V)
    write_rows(fh, "3 %d %d %d\n", F)
