"""Time reading and writing 1 M-face mesh files, ours against trimesh, meshio and plyfile.

Mesh: an icosphere made here by midpoint subdivision of the icosahedron (``--level 8``:
655,362 vertices, 1,310,720 faces). Files are written once into a temporary directory:
binary PLY (ours: float64; also trimesh's float32 one), OBJ with Python's round-trip
digits (ours) and with 8 decimals (trimesh's), binary STL and ASCII PLY.

For every case the median CPU time (``time.process_time``, so that other jobs on the
machine disturb it less) of ``--repeat`` runs is printed for us (and our median wall time:
the goal is wall time) and each installed peer,
with the ratio peer / ours (> 1: we are faster) and the goal (< 2 s for reading the
binary PLY and the OBJ). Reading means "to validated-free arrays" for the peers and to
*validated* ``(V, F)`` for us (``read_mesh`` includes the full manifold check), so the
comparison is conservative. Peers read with their fastest correct settings: trimesh
``process=False`` (``maintain_order=True`` for OBJ, else it splits vertices at UV seams),
plyfile with ``known_list_len`` (its general path is ~100x slower).

Usage: ``python benchmarks/bench_io.py [--level 8] [--repeat 3]``.
"""

import argparse
import os
import statistics
import tempfile
import time
import warnings

import numpy as np

from bclss_runtime import compiled_fans
from bclss_runtime.mesh import validate_mesh
from bclss_runtime.mesh_io import read_mesh, read_mesh_file, write_mesh
from bclss_runtime.text_tokens import write_rows

GOAL = 2.0


def icosphere(level):
    """Icosahedron refined ``level`` times by edge midpoints pushed to the unit sphere."""
    t = (1 + 5 ** 0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
                  [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    V /= np.linalg.norm(V, axis=1)[:, None]
    for _ in range(level):
        m, n = F.shape[0], V.shape[0]
        E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(E, axis=0, return_inverse=True)
        inv = inv.ravel()
        M = V[uniq].mean(axis=1)
        V = np.vstack([V, M / np.linalg.norm(M, axis=1)[:, None]])
        a, b, c = F.T
        ab, bc, ca = n + inv[:m], n + inv[m:2 * m], n + inv[2 * m:]
        F = np.concatenate([np.stack(s, 1) for s in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return V, F


def cpu_median(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.process_time()
        fn()
        times.append(time.process_time() - t)
    return statistics.median(times)


def cpu_wall_median(fn, repeat):
    """Median CPU and median wall seconds of ``repeat`` runs."""
    cpu, wall = [], []
    for _ in range(repeat):
        c, w = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return statistics.median(cpu), statistics.median(wall)


def peers_read():
    peers = {}
    try:
        import trimesh

        def tm(path):
            kw = {"maintain_order": True} if path.endswith(".obj") else {}
            m = trimesh.load(path, process=False, force="mesh", **kw)
            return m.vertices, m.faces

        peers["trimesh"] = tm
    except ImportError:
        pass
    try:
        import meshio

        def mi(path):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = getattr(meshio, os.path.splitext(path)[1][1:]).read(path)
            return m.points, m.cells_dict["triangle"]

        peers["meshio"] = mi
    except ImportError:
        pass
    try:
        import plyfile

        def pf(path):
            if not path.endswith(".ply"):
                raise NotImplementedError
            p = plyfile.PlyData.read(path, known_list_len={"face": {"vertex_indices": 3}})
            v = p["vertex"]
            return np.stack([v["x"], v["y"], v["z"]], 1), np.asarray(p["face"]["vertex_indices"])

        peers["plyfile"] = pf
    except ImportError:
        pass
    return peers


def peers_write():
    peers = {}
    try:
        import trimesh

        def tw(path, V, F):
            kw = {"encoding": "binary"} if path.endswith(".ply") else {}
            trimesh.Trimesh(V, F, process=False).export(path, **kw)

        peers["trimesh"] = tw
    except ImportError:
        pass
    try:
        import meshio

        def mw(path, V, F):
            fmt = os.path.splitext(path)[1][1:]
            kw = {"binary": True} if fmt in ("ply", "stl") else {}
            getattr(meshio, fmt).write(path, meshio.Mesh(V, [("triangle", F)]), **kw)

        peers["meshio"] = mw
    except ImportError:
        pass
    return peers


def row(case, ours, peers, goal, wall=None):
    cells = [f"{case:<34}", f"{ours:7.2f}" + (f" ({wall:5.2f} wall)" if wall is not None else "")]
    for name, t in peers.items():
        cells.append(f"{name} {t:6.2f} ({t / ours:4.1f}x)" if t is not None else f"{name}    n/a      ")
    if goal:
        met = ours < goal and (wall is None or wall < goal)
        cells.append(f"goal < {goal:.0f} s (CPU and wall): {'met' if met else 'NOT MET'}")
    print("  ".join(cells), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--level", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    V, F = icosphere(args.level)
    print(f"icosphere level {args.level}: {V.shape[0]} vertices, {F.shape[0]} faces; "
          f"median CPU seconds of {args.repeat} runs; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores at start; compiled kernel (numba) "
          f"{'on' if compiled_fans.enabled() else 'off'} (BCLSS_COMPILED=0 turns it off)")
    with tempfile.TemporaryDirectory() as d:
        files = {ext: os.path.join(d, f"ours.{ext}") for ext in ("ply", "obj", "stl", "off")}
        for path in files.values():
            write_mesh(path, V, F, validate=False)
        obj8 = os.path.join(d, "eight_decimals.obj")
        with open(obj8, "wb") as fh:
            write_rows(fh, "v %.8f %.8f %.8f\n", V)
            write_rows(fh, "f %d %d %d\n", F + 1)
        ply_ascii = os.path.join(d, "ascii.ply")
        with open(ply_ascii, "wb") as fh:
            fh.write(f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\n"
                     f"property float z\nelement face {len(F)}\nproperty list uchar int vertex_indices\n"
                     f"end_header\n".encode())
            write_rows(fh, "%.8f %.8f %.8f\n", V)
            write_rows(fh, "3 %d %d %d\n", F)
        cases = [("read PLY binary float64", files["ply"], GOAL),
                 ("read OBJ round-trip digits", files["obj"], GOAL),
                 ("read OBJ 8 decimals", obj8, GOAL),
                 ("read STL binary (welding)", files["stl"], None),
                 ("read OFF round-trip digits", files["off"], None),
                 ("read PLY ascii 8 decimals", ply_ascii, None)]
        readers = peers_read()
        Vv, Fv = read_mesh(files["ply"])
        check = cpu_median(lambda: validate_mesh(Vv, Fv), args.repeat)
        print(f"\nreading (ours: read_mesh, validated; validate_mesh alone takes {check:.2f} s of it)")
        for case, path, goal in cases:
            ours, wall = cpu_wall_median(lambda: read_mesh(path), args.repeat)
            peer_t = {}
            for name, fn in readers.items():
                try:
                    peer_t[name] = cpu_median(lambda: fn(path), args.repeat)
                except Exception:  # a peer that cannot read this file / format
                    peer_t[name] = None
            row(case, ours, peer_t, goal, wall)
        mesh_file = cpu_wall_median(lambda: read_mesh_file(files["obj"]), args.repeat)
        print(f"(read_mesh_file of the OBJ, which also builds the Mesh's full connectivity: "
              f"{mesh_file[0]:.2f} s CPU, {mesh_file[1]:.2f} s wall)")
        writers = peers_write()
        print("\nwriting (ours: write_mesh validate=False / validate=True)")
        for ext in ("ply", "obj", "stl", "off"):
            path = os.path.join(d, f"w.{ext}")
            ours = cpu_median(lambda: write_mesh(path, V, F, validate=False), args.repeat)
            checked = cpu_median(lambda: write_mesh(path, V, F), 1)
            peer_t = {}
            for name, fn in writers.items():
                try:
                    peer_t[name] = cpu_median(lambda: fn(os.path.join(d, f"p.{ext}"), V, F), 1)
                except Exception:
                    peer_t[name] = None
            row(f"write {ext.upper()} (validated: {checked:.2f} s)", ours, peer_t, None)


if __name__ == "__main__":
    main()
