"""Benchmark: generation time of the procedural head vs. a plain sphere of the same vertex count.

Run: python bench/bench_head.py

Baseline, measured in the same run: ``pyvista.Sphere`` (VTK's vtkSphereSource, a UV sphere) with about the
same number of vertices, i.e. the cost of producing a trivial closed mesh of that size. The first head call
also builds the resolution-independent geometry tables and base mesh (cached per process); that one-off
cost is reported on its own line, the per-size times exclude it (best of 3, one run at 50 000).
"""

from __future__ import annotations

import os
import time

import numpy as np


def _best(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    from afm.head import HeadProportions, generate_head
    from afm.head.generate import _base

    t0 = time.perf_counter()
    _base(HeadProportions())
    print(f"one-off setup (geometry tables + base mesh, cached): {time.perf_counter() - t0:.2f} s")
    print(
        f"{'vertices':>9} {'head [s]':>9} {'sphere [s]':>11} {'ratio':>7} {'skin V':>7} {'all parts V':>12}"
    )
    for n in (500, 2000, 10000, 50000):
        repeat = 3 if n <= 10000 else 1
        t_head, head = _best(lambda n=n: generate_head(n), repeat)
        res = max(4, int(round(np.sqrt(n))))
        t_sph, sph = _best(
            lambda r=res: pv.Sphere(theta_resolution=r, phi_resolution=r + 2), repeat
        )
        total = sum(len(p.vertices) for p in head.parts.values())
        print(
            f"{n:>9} {t_head:>9.3f} {t_sph:>11.4f} {t_head / t_sph:>7.0f} "
            f"{len(head.parts['skin'].vertices):>7} {total:>12}   (sphere: {sph.n_points} vertices)"
        )


if __name__ == "__main__":
    main()
