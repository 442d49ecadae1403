"""Certificates in the table file: ``bclss-tables certify`` and ``verify-certificates``.

One digest group ``bclss/certificates`` (tables/SCHEMA.md), per valence and scheme
``valence_NN/<scheme>/...``:

- ``r_min``, ``r_max`` (2,) f8: the proven enclosure [lower, upper];
- ``r_min_T`` / ``r_max_S`` () f8: the t- (s-) range of the box proof, ``r_min_tree`` /
  ``r_max_tree`` (K,) u1 its bisection tree, ``r_min_witness`` / ``r_max_witness`` (5,) f8
  (patch, u, v, theta, r) the witness point;
- ``jacobian_tree`` (K,) u1 and ``jacobian_sign`` () i8: the characteristic map's
  Jacobian has this sign on the whole ring;
- ``psi3_elliptic_tree`` / ``psi45_hyperbolic_tree`` (K,) u1 where the table sets those
  flags: D > 0 at r = 0 (D < 0 at r = 1 for every theta) on the whole ring; both together
  prove ``rows_monotone`` (a quadratic in r positive at 0 and negative at 1 has exactly
  one root in (0, 1));
- where r_max = 1 (or r_min = 0) is the claim: ``r_max_one_witness`` (4,) f8
  (patch, u, v, theta) with D > 0 at r = 1, ``r_min_zero_witness`` (3,) f8 (patch, u, v)
  with D < 0 at r = 0; they also disprove psi45_hyperbolic (psi3_elliptic), so every flag
  of the table is proven either way.

:func:`certify_datasets` computes them (deterministic: same inputs, same bytes);
:func:`verify_certificates` re-proves every stored box without a search, re-evaluates
every witness in arb and checks that the table's own r_min / r_max lie in the enclosures.
"""

import time

import numpy as np

from .certificates import CertificateError, check_leaves, decode, roots_for, stored_items
from .bound_certificates import certify_bound, d_at_arb
from .certify import prove
from .enclosures import ARB_PREC, patch_polynomials
from .table1 import outward

__all__ = ["GROUP", "certify_valence", "certify_datasets", "verify_certificates", "structure_witness"]

GROUP = "bclss/certificates"
CERTIFIED_RANGE = (5, 24)  # enclosures of r_min / r_max where they are not 0 or 1; the rest for all
WIDTHS = (4e-9, 1e-7)  # enclosure widths tried in turn (4e-9 closes for every BCLSS n = 5, 7..24)
MAX_BOXES = 1_500_000  # boxes tested per attempt (the largest BCLSS proof, n = 21's r_min: 137k leaves, about 275k)
FLAG_BOXES = 1_000_000  # per monotone-row flag (the largest, Loop n = 64's psi45_hyperbolic: 145k leaves, about 290k)


def _prefix(n, scheme):
    return f"{GROUP}/valence_{n:02d}/{scheme}"


def structure_witness(n, scheme, at, kind):
    """Witness that r_max = 1 (kind "max": D > 0 at r = 1) or r_min = 0 ("min": D < 0 at r = 0).

    ``at`` is the table's attaining point (tri, x1, x2, theta, s, t). Returns the witness
    array, or None when the sign is not proven there.
    """
    from .bound_certificates import _uv

    poly = patch_polynomials(n, scheme)
    tri, u, v = _uv(poly, at)
    theta = float(at[3])
    D = d_at_arb(poly, tri, u, v, theta, 1.0 if kind == "max" else 0.0)
    if kind == "max" and D > 0:
        return np.array([tri, u, v, theta])
    if kind == "min" and D < 0:
        return np.array([tri, u, v])
    return None


def certify_valence(n, scheme, tables, bounds=True):
    """Datasets and a summary line of one valence and scheme."""
    t0 = time.process_time()
    p = _prefix(n, scheme)
    out, notes = {}, []
    poly = patch_polynomials(n, scheme)
    from .bound_certificates import _uv

    t_, u_, v_ = _uv(poly, [0, 0.25, 0.25])
    sign = 1 if d_jacobian_sign(poly, t_, u_, v_) > 0 else -1
    jac = prove(poly, "jacobian", sign=sign)
    if not jac.ok:
        notes.append(f"Jacobian: NOT CERTIFIED ({jac.failure})")
    else:
        notes.append(f"Jacobian sign {sign:+d} ({jac.leaves} boxes)")
        out[f"{p}/jacobian_tree"] = (jac.tree, {"meaning": f"bisection tree: sign {sign} * J > 0 on every box",
                                                "leaves": jac.leaves, "depth": jac.depth})
        out[f"{p}/jacobian_sign"] = (np.int64(sign), {"meaning": "sign of the Jacobian of the characteristic map"})
    for flag, kind in (("psi3_elliptic", "min"), ("psi45_hyperbolic", "max")):
        # wherever the table claims it (D > 0 at r = 0 / D < 0 at r = 1 for every theta); where it
        # says 0, the structure witness below (D < 0 at r = 0 / D > 0 at r = 1) proves that
        if int(tables.get(n, scheme, flag)):
            res = prove(poly, kind, 0.0, max_boxes=FLAG_BOXES)
            if res.ok:
                out[f"{p}/{flag}_tree"] = (res.tree, {"meaning": "bisection tree of: D > 0 at r = 0" if kind == "min"
                                                      else "bisection tree of: D < 0 at r = 1, every theta",
                                                      "leaves": res.leaves, "depth": res.depth})
                notes.append(f"{flag} ({res.leaves} boxes)")
            else:
                notes.append(f"{flag}: NOT CERTIFIED ({res.failure})")
    for kind in ("min", "max"):
        name = f"r_{kind}"
        val = float(tables.get(n, scheme, name))
        at = np.asarray(tables.get(n, scheme, name + "_at"), dtype=np.float64)
        trivial = (kind == "min" and val == 0.0) or (kind == "max" and val == 1.0)
        if trivial:
            w = structure_witness(n, scheme, at, kind)
            if w is None:
                notes.append(f"{name} = {val}: no witness at the stored point")
            else:
                key = "r_max_one_witness" if kind == "max" else "r_min_zero_witness"
                out[f"{p}/{key}"] = (w, {"meaning": "D > 0 at r = 1 here" if kind == "max" else "D < 0 at r = 0 here"})
                notes.append(f"{name} = {val:g} witnessed")
            continue
        if not bounds or not CERTIFIED_RANGE[0] <= n <= CERTIFIED_RANGE[1]:
            continue
        try:
            c = certify_bound(n, scheme, kind, val, at, widths=WIDTHS, max_boxes=MAX_BOXES)
        except ArithmeticError as exc:
            notes.append(f"{name}: NOT CERTIFIED ({exc})")
            continue
        rng = "r_min_T" if kind == "min" else "r_max_S"
        claim = ("D > 0 for t = r/(1-r) in [0, T]" if kind == "min" else "D < 0 for s = (1-r)/r in [0, S]")
        out[f"{p}/{name}"] = (np.array([c.lower, c.upper]), {"meaning": f"proven enclosure of {name}"})
        out[f"{p}/{rng}"] = (np.float64(c.T), {"meaning": claim})
        out[f"{p}/{name}_tree"] = (c.proof.tree, {"meaning": f"bisection tree of: {claim}", "leaves": c.proof.leaves,
                                                  "depth": c.proof.depth, "cpu_seconds": round(c.proof.cpu, 1)})
        out[f"{p}/{name}_witness"] = (np.array(c.witness, dtype=np.float64),
                                      {"meaning": "(patch, u, v, theta, r): D < 0" if kind == "min" else
                                       "(patch, u, v, theta, r): D > 0"})
        notes.append(f"{name} in {outward(c.lower, c.upper)} (width {c.upper - c.lower:.1e}, "
                     f"{c.proof.leaves} boxes, depth {c.proof.depth}, {c.proof.cpu:.1f} s)")
    return out, f"n = {n:2d} {scheme}: " + "; ".join(notes) + f" [{time.process_time() - t0:.1f} s]"


def d_jacobian_sign(poly, tri, u, v):
    """The Jacobian of (psi1, psi2) at one point, as an arb ball."""
    from .enclosures import evaluate_point_arb

    d = evaluate_point_arb(poly, tri, u, v)
    return d[0][(1, 0)] * d[1][(0, 1)] - d[1][(1, 0)] * d[0][(0, 1)]


def _one(job):
    n, scheme, path, bounds = job
    from bclss_runtime.table_file import load_tables

    return certify_valence(n, scheme, load_tables(path), bounds)


def certify_datasets(valences, schemes, path, workers=1, bounds=("bclss",), log=print):
    """Certificates of all valences and schemes (process pool with ``workers`` > 1).

    ``bounds``: the schemes whose r_min / r_max enclosures are computed (the others get
    regularity and structure only).
    """
    jobs = [(n, s, str(path), s in bounds) for s in schemes for n in valences]
    datasets = {}
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            results = list(ex.map(_one, jobs))
    else:
        results = map(_one, jobs)
    for out, line in results:
        datasets.update(out)
        log(line)
    return datasets


def verify_certificates(tables, log=print):
    """Re-prove every certificate in ``tables`` (no search) and check the table's bounds.

    Returns
    -------
    count : int
        Claims checked.

    Raises
    ------
    CertificateError
        The first claim that fails, named.
    """
    from flint import arb, ctx

    checked = 0
    for (vkey, scheme), have in stored_items(tables, GROUP).items():
        n = int(vkey.split("_")[1])
        p = f"{GROUP}/{vkey}/{scheme}"
        poly = patch_polynomials(n, scheme)
        t0 = time.process_time()
        where = f"n = {n} {scheme}"
        if "jacobian_tree" in have:
            sign = int(tables.dataset(f"{p}/jacobian_sign"))
            roots = roots_for("jacobian")
            check_leaves(poly, decode(tables.dataset(f"{p}/jacobian_tree"), roots), "jacobian", sign=sign)
            checked += 1
        for kind in ("min", "max"):
            name = f"r_{kind}"
            if name not in have:
                continue
            lower, upper = (float(x) for x in tables.dataset(f"{p}/{name}"))
            T = float(tables.dataset(f"{p}/{'r_min_T' if kind == 'min' else 'r_max_S'}"))
            ctx.prec = ARB_PREC
            t = arb(T)
            proven = (t / (1 + t)) if kind == "min" else (1 / (1 + t))
            if (kind == "min" and not proven >= lower) or (kind == "max" and not proven <= upper):
                raise CertificateError(f"{where}: the stored {name} bound is not what the box proof's range gives")
            check_leaves(poly, decode(tables.dataset(f"{p}/{name}_tree"), roots_for(kind)), kind, T)
            tri, u, v, theta, r = (float(x) for x in tables.dataset(f"{p}/{name}_witness"))
            D = d_at_arb(poly, int(tri), u, v, theta, r)
            wit = upper if kind == "min" else lower
            if r != wit or not ((kind == "min" and D < 0) or (kind == "max" and D > 0)):
                raise CertificateError(f"{where}: the {name} witness does not have the claimed sign at r = {wit}")
            shipped = float(tables.get(n, scheme, name))
            if not lower <= shipped <= upper:
                raise CertificateError(f"{where}: the table's {name} = {shipped!r} lies outside the proven "
                                       f"[{lower!r}, {upper!r}]")
            checked += 1
        for flag, kind in (("psi3_elliptic", "min"), ("psi45_hyperbolic", "max")):
            if f"{flag}_tree" in have:
                check_leaves(poly, decode(tables.dataset(f"{p}/{flag}_tree"), roots_for(kind)), kind, 0.0)
                if not int(tables.get(n, scheme, flag)):
                    raise CertificateError(f"{where}: the table's {flag} = 0 contradicts its certificate")
                checked += 1
        if {"psi3_elliptic_tree", "psi45_hyperbolic_tree"} <= have and not int(tables.get(n, scheme, "rows_monotone")):
            raise CertificateError(f"{where}: the table's rows_monotone = 0 contradicts the proven psi3_elliptic "
                                   "and psi45_hyperbolic")
        # a structure witness disproves a flag: D < 0 at r = 0 (psi3_elliptic), D > 0 at r = 1 (psi45_hyperbolic)
        for key, flag in (("r_min_zero_witness", "psi3_elliptic"), ("r_max_one_witness", "psi45_hyperbolic")):
            if key in have and (int(tables.get(n, scheme, flag)) or int(tables.get(n, scheme, "rows_monotone"))):
                raise CertificateError(f"{where}: the table sets {flag} or rows_monotone, but {key} disproves it")
        for key, kind in (("r_max_one_witness", "max"), ("r_min_zero_witness", "min")):
            if key in have:
                w = [float(x) for x in tables.dataset(f"{p}/{key}")]
                theta = w[3] if kind == "max" else 0.0
                D = d_at_arb(poly, int(w[0]), w[1], w[2], theta, 1.0 if kind == "max" else 0.0)
                if not ((kind == "max" and D > 0) or (kind == "min" and D < 0)):
                    raise CertificateError(f"{where}: {key} does not have the claimed sign")
                shipped = float(tables.get(n, scheme, f"r_{kind}"))
                if shipped != (1.0 if kind == "max" else 0.0):
                    raise CertificateError(f"{where}: the table's r_{kind} = {shipped!r} contradicts {key}")
                checked += 1
        log(f"{where}: {', '.join(sorted(h for h in have if not h.endswith(('_T', '_S', '_sign'))))} "
            f"verified ({time.process_time() - t0:.1f} s)")
    return checked


def rewrite_with(path, new, command, groups=(GROUP,)):
    """Rewrite the table file at ``path`` with the digest ``groups`` replaced by ``new``.

    Every other dataset keeps its data and attributes; the root attribute ``command``
    becomes the file's old command, without an earlier run of the same ``bclss-tables``
    subcommand, followed by ``command``; the write is atomic
    (:func:`generator.table_writer.write_tables`).
    """
    import h5py

    from bclss_runtime.table_schema import CONTENTS

    from .table_writer import write_tables

    datasets, extra = {}, {}
    skip = {"format", "format_version", "generator_version", "library_versions", "command", "created",
            "content_digest", "schema"}
    prefixes = tuple(g + "/" for g in groups)
    with h5py.File(path, "r") as f:
        old_command = str(f.attrs.get("command", ""))
        for k, v in f.attrs.items():
            if k not in skip:
                extra[k] = v

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name != CONTENTS and not name.startswith(prefixes):
                datasets[name] = (obj[()], dict(obj.attrs))

        f.visititems(visit)
    datasets.update(new)
    steps = [c for c in old_command.split(" && ") if c and _subcommand(c) != _subcommand(command)]
    return write_tables(path, datasets, " && ".join(steps + [command]), extra_attrs=extra)


def _subcommand(command):
    """``certify`` of ``bclss-tables certify --valence 5``; the first word if there is no second."""
    words = command.split()
    return words[1] if len(words) > 1 else (words[0] if words else "")
