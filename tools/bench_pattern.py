"""Eq. 9's fixed pattern: the pairs within each node's r_e (what jellywarp uses) against the
superset of every pair within max_radius_ratio r_e = 3.15 spacings (what a growing r_e near a body
would need): nonzeros, UMFPACK numeric factorization and solve, 100 x 100, one BLAS thread.

    .venv/bin/python tools/bench_pattern.py
"""
import time
from pathlib import Path

import numpy as np
import warp as wp

from jellywarp.fluid import FluidModel
from jellywarp.scene import load_scene
from jellywarp.solvers import make_solver

wp.config.log_level = wp.LOG_WARNING
CAVITY = Path(__file__).resolve().parent.parent / "scenes" / "cavity.toml"
CASES = (("pairs within r_e = 2.1 h (jellywarp's)", []),
         ("superset within 1.5 r_e = 3.15 h", ["method.effective_radius=3.15",
                                               "method.max_radius_ratio=1.0"]))


def timed(fn, repeats=10) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


print(f"{'pattern':40} {'nnz':>8} {'per row':>8} {'factor ms':>10} {'solve ms':>9}")
for label, overrides in CASES:
    scene = load_scene(CAVITY, ["domain.resolution=[100,100]"] + overrides)
    p = FluidModel(scene, "cpu").pattern
    solver = make_solver("umfpack")
    solver.analyse(p, "cpu", 1, 1, 1)   # a batch of one, one right side, one value set
    rhs = np.random.default_rng(0).normal(size=p.size)
    rhs[-1] = 0.0
    values = wp.array(p.canonical[None], dtype=wp.float64, device="cpu")
    running = wp.ones(1, dtype=wp.int32, device="cpu")
    rhs = wp.array(rhs[None, None], dtype=wp.float64, device="cpu")
    out = wp.zeros((1, 1, p.size), dtype=wp.float64, device="cpu")
    factor = timed(lambda: solver.factor(values, running))
    solve = timed(lambda: solver.solve(rhs, out, running))
    print(f"{label:40} {p.nnz:>8} {p.nnz / p.size:>8.1f} {1e3 * factor:>10.1f} {1e3 * solve:>9.2f}")
