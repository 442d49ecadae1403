"""Checking certificates: replay the bisection tree, re-prove every leaf box, check witnesses.

A certificate of one claim is the preorder bisection tree of :func:`generator.certify.prove`
(one byte per node: 0 a proven leaf, 1 + d a split along dimension d = s, tau, theta, t)
over the roots of :func:`generator.certify.root_boxes`. :func:`decode` rebuilds the leaf
boxes from it (the leaves of a bisection tree tile the roots exactly, so coverage holds
by construction; a truncated or overlong code is rejected); :func:`check_claim` re-proves
every leaf in batches with the same box tests, without any search. A leaf list given
directly (:func:`check_tiling`) is checked to tile the roots before it is re-proven.
"""

import numpy as np

from .certify import DIMS, Boxes, root_boxes

__all__ = ["CertificateError", "stored_items", "decode", "check_tiling", "check_leaves"]


class CertificateError(ValueError):
    """A certificate does not prove its claim (named in the message)."""


def stored_items(tables, group):
    """The datasets a certificate group stores, per valence and scheme.

    Returns
    -------
    dict
        ``(valence_NN, scheme) -> set of item names`` (paths below ``group/valence_NN/scheme``),
        in sorted key order.
    """
    out = {}
    for name in tables.dataset_names():
        if name.startswith(group + "/"):
            vkey, scheme, *item = name[len(group) + 1:].split("/")
            out.setdefault((vkey, scheme), set()).add("/".join(item))
    return dict(sorted(out.items()))


def decode(tree, roots):
    """Leaf boxes of a preorder bisection tree.

    Parameters
    ----------
    tree : (nodes,) uint8
    roots : Boxes

    Returns
    -------
    Boxes
        The leaves, in preorder.

    Raises
    ------
    CertificateError
        A code outside 0..4, or the tree ends early or has bytes left over.
    """
    tree = np.asarray(tree, dtype=np.uint8)
    if tree.size and int(tree.max()) > DIMS:
        raise CertificateError(f"bisection code {int(tree.max())} outside 0..{DIMS}")
    codes = tree.tolist()
    pos = 0
    tri, L, I = [], [], []
    for r in range(len(roots)):
        stack = [(roots.L[r].tolist(), roots.i[r].tolist())]
        while stack:
            if pos >= len(codes):
                raise CertificateError(f"bisection tree ends early (root {r})")
            lv, ix = stack.pop()
            c = codes[pos]
            pos += 1
            if c == 0:
                tri.append(int(roots.tri[r]))
                L.append(lv)
                I.append(ix)
                continue
            d = c - 1
            lv2 = list(lv)
            lv2[d] += 1
            lo, hi = list(ix), list(ix)
            lo[d], hi[d] = 2 * ix[d], 2 * ix[d] + 1
            stack.append((lv2, hi))
            stack.append((lv2, lo))
    if pos != len(codes):
        raise CertificateError(f"bisection tree has {len(codes) - pos} bytes left over")
    return Boxes(np.array(tri, np.int64), np.array(L, np.int64).reshape(-1, DIMS),
                 np.array(I, np.int64).reshape(-1, DIMS))


def check_tiling(leaves, roots, dims=DIMS):
    """Check that dyadic boxes tile the roots exactly (no gap, no overlap).

    Parameters
    ----------
    leaves, roots : Boxes
    dims : int
        Dimensions that count (the Jacobian proofs use s, tau only).

    Raises
    ------
    CertificateError
        A gap or an overlap, naming the box.

    Notes
    -----
    Recursive: a set of boxes tiles a dyadic box R iff it is {R}, or some dimension is
    finer than R in every box and the boxes in each half of R tile that half.
    """
    for r in range(len(roots)):
        sel = np.flatnonzero(leaves.tri == roots.tri[r])
        _tile(leaves.L[sel, :dims], leaves.i[sel, :dims], roots.L[r, :dims], roots.i[r, :dims], r)


def _tile(L, I, rl, ri, r):
    stack = [(np.arange(len(L)), np.asarray(rl), np.asarray(ri))]
    while stack:
        idx, lv, ix = stack.pop()
        if idx.size == 0:
            raise CertificateError(f"root {r}: a gap at levels {lv.tolist()} indices {ix.tolist()}")
        sub_L, sub_I = L[idx], I[idx]
        # boxes inside this node: they must lie in it (checked when splitting)
        if idx.size == 1 and np.array_equal(sub_L[0], lv) and np.array_equal(sub_I[0], ix):
            continue
        finer = np.all(sub_L > lv[None, :], axis=0)
        if not finer.any():
            raise CertificateError(f"root {r}: boxes overlap at levels {lv.tolist()} indices {ix.tolist()}")
        d = int(np.argmax(finer))
        shift = sub_L[:, d] - lv[d] - 1
        half = (sub_I[:, d] >> shift) - 2 * ix[d]
        if np.any((half != 0) & (half != 1)):
            raise CertificateError(f"root {r}: a box outside levels {lv.tolist()} indices {ix.tolist()}")
        lv2 = lv.copy()
        lv2[d] += 1
        for h in (0, 1):
            ix2 = ix.copy()
            ix2[d] = 2 * ix[d] + h
            stack.append((idx[half == h], lv2, ix2))


def check_leaves(poly, leaves, kind, T=0.0, sign=1, batch=4096, t_scale=None):
    """Re-prove every leaf box; raise at the first one that fails.

    ``T``, ``t_scale``: as :func:`generator.certify.test_boxes` (a t-range per theta cell).

    Raises
    ------
    CertificateError
        A leaf box is not proven by the box tests (or the claim is refuted at its centre).
    """
    from .certify import one_blas_thread

    with one_blas_thread():
        _check_leaves(poly, leaves, kind, T, sign, batch, t_scale)


def _check_leaves(poly, leaves, kind, T, sign, batch, t_scale=None):
    from .certify import test_boxes, test_jacobian

    for a in range(0, len(leaves), batch):
        bx = leaves.take(slice(a, a + batch))
        if kind == "jacobian":
            proven, refuted, _ = test_jacobian(poly, bx, sign)
        else:
            proven, refuted, _ = test_boxes(poly, bx, kind, T, t_scale)
        bad = np.flatnonzero(~proven)
        if bad.size:
            k = int(bad[0])
            raise CertificateError(f"box {a + k} (patch {int(bx.tri[k])}, levels {bx.L[k].tolist()}, "
                                   f"indices {bx.i[k].tolist()}) is not proven")


def roots_for(kind):
    """The roots of a claim's tree (the Jacobian's use theta level 2 as a placeholder)."""
    roots = root_boxes()
    if kind == "jacobian":
        roots.L[:, 2] = 2
    return roots
