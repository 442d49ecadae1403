"""Time bclss subdivision against libigl, trimesh and VTK on the same meshes, in one run.

Meshes: an icosphere of 20,480 faces (trimesh.creation.icosphere(subdivisions=5)) at
levels 1, 2, 3, and the bundled bunny (902 faces) at levels 1..3. Prints the median of
``--repeat`` runs per library, the ratio peer/ours (> 1: we are faster) and the peak
traced memory (tracemalloc) of our ``subdivide`` against the size of its output arrays.

Peers: igl.loop (libigl; Warren's beta 3/(8n)), trimesh.remesh.subdivide_loop (Loop 1987
beta, pure numpy), vtkLoopSubdivisionFilter (VTK). A peer that is not installed is
skipped. Usage: ``python benchmarks/bench_subdivide.py [--repeat 5]``.
"""

import argparse
import statistics
import time
import tracemalloc

import numpy as np

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.subdivision import subdivide


def _peers():
    peers = {}
    try:
        import igl

        peers["libigl"] = lambda V, F, k: igl.loop(V, F, k)
    except ImportError:
        pass
    try:
        import trimesh.remesh

        peers["trimesh"] = lambda V, F, k: trimesh.remesh.subdivide_loop(V, F, iterations=k)
    except ImportError:
        pass
    try:
        import vtk
        from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

        def vtk_loop(V, F, k):
            pts = vtk.vtkPoints()
            pts.SetData(numpy_to_vtk(V, deep=True))
            offsets = np.arange(0, 3 * len(F) + 1, 3, dtype=np.int64)
            ca = vtk.vtkCellArray()
            ca.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True),
                       numpy_to_vtkIdTypeArray(F.astype(np.int64).ravel(), deep=True))
            poly = vtk.vtkPolyData()
            poly.SetPoints(pts)
            poly.SetPolys(ca)
            flt = vtk.vtkLoopSubdivisionFilter()
            flt.SetNumberOfSubdivisions(k)
            flt.SetInputData(poly)
            flt.Update()
            return flt.GetOutput()

        peers["vtk"] = vtk_loop
    except ImportError:
        pass
    return peers


def _median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _peak_memory(V, F, k, scheme):
    tracemalloc.start()
    Vo, Fo = subdivide(V, F, k, scheme)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak, Vo.nbytes + Fo.nbytes


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=5)
    meshes = {"icosphere-20480": (np.array(ico.vertices), np.array(ico.faces, dtype=np.int64))}
    meshes["bunny-902"] = bundled_mesh("bunny")
    peers = _peers()
    print(f"peers: {', '.join(peers) or 'none'}; median of {args.repeat} runs; ratio = peer / ours")
    header = f"{'mesh':16s} {'lv':>2s} {'faces out':>10s} {'bclss s':>9s} {'loop s':>9s}"
    header += "".join(f" {name + ' s':>11s} {'ratio':>6s}" for name in peers)
    header += f" {'peak MB':>8s} {'out MB':>7s} {'peak/out':>8s}"
    print(header)
    for name, (V, F) in meshes.items():
        for k in (1, 2, 3):
            subdivide(V, F, k, "bclss")  # warm-up
            t_b = _median_time(lambda: subdivide(V, F, k, "bclss"), args.repeat)
            t_l = _median_time(lambda: subdivide(V, F, k, "loop"), args.repeat)
            row = f"{name:16s} {k:2d} {len(F) * 4**k:10d} {t_b:9.4f} {t_l:9.4f}"
            for fn in peers.values():
                fn(V, F, k)
                t_p = _median_time(lambda: fn(V, F, k), args.repeat)
                row += f" {t_p:11.4f} {t_p / t_l:6.2f}"
            peak, out = _peak_memory(V, F, k, "bclss")
            row += f" {peak / 1e6:8.1f} {out / 1e6:7.1f} {peak / out:8.2f}"
            print(row, flush=True)


if __name__ == "__main__":
    main()
