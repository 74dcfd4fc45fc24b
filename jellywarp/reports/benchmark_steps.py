"""`jellywarp benchmark`: a batch's step timed phase by phase over grid sizes and batch sizes
(docs/design.md); the creatures' strokes differ (``stroke_variants``)."""

import re
import time
from pathlib import Path

import numpy as np
import warp as wp

from jellywarp.batch import Batch
from jellywarp.devices import check_device
from jellywarp.reports.common import write_csv
from jellywarp.run import creature_of
from jellywarp.scene import SceneError, load_scene, with_value


def stroke_variants(scene, count: int) -> list:
    """``count`` copies of a bell scene whose strokes differ: the contracted control points
    moved toward their rest places by factors from 0.9 to 1.1 of the scene's displacement."""
    b = scene.bell
    factors = np.linspace(0.9, 1.1, count) if count > 1 else [1.0]
    q, d = np.array(b.rest_controls), np.array(b.contracted_controls)
    return [with_value(scene, "bell.contracted_controls", (q + f * (d - q)).tolist())
            for f in factors]


def _peak_memory(report: str) -> float:
    """The largest 'Peak usage' of a Warp allocation report [MB]."""
    peak = report.split("Peak usage:")[1].split("Live allocations:")[0]
    units = {"B": 1e-6, "KB": 1e-3, "MB": 1.0, "GB": 1e3}
    found = [float(v) * units[u] for v, u in re.findall(r"([0-9.]+) (B|KB|MB|GB)", peak)]
    return max(found) if found else 0.0


def device_used_mb(dev) -> float:
    """Memory in use on the whole device (every process, cuMemGetInfo: total - free) [MB]; 0
    on the CPU."""
    return (dev.total_memory - dev.free_memory) / 1e6 if dev.is_cuda else 0.0


def _graph_timings(batch, steps: int) -> dict:
    """ms per step of ``steps`` more steps without a sync per phase: as launched, then replayed
    as CUDA graphs (Batch.capture_graphs: the solver's calls between two graphs)."""
    dev, timer = batch.device, batch.timer
    timer.synchronize = False

    def timed() -> float:
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        for _ in range(steps):
            batch.step()
        wp.synchronize_device(dev)
        return 1e3 * (time.perf_counter() - t0) / steps

    eager = timed()
    batch.capture_graphs()
    return dict(eager_ms=eager, graph_ms=timed())


def benchmark(args) -> int:
    """`jellywarp benchmark [--scene SCENE] [--batch 1,4,16] [--solver NAME]`: a batch of B
    creatures (whose strokes differ, in a bell scene) per grid size: ms per batch step by phase,
    kernel launches per step, creature-cycles and particle-steps per second, peak Warp memory
    and the peak in use on the whole device (sampled after set-up and after every step)."""
    check_device(args.device)
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
        batches = [int(s) for s in args.batch.split(",")]
    except ValueError:
        raise SceneError(f"--sizes {args.sizes} --batch {args.batch}: expected integers like "
                         "50,100 and 1,4,16") from None
    if min(batches) < 1:
        raise SceneError(f"--batch {args.batch}: a batch holds at least one creature")
    dev = wp.get_device(args.device)
    sets = list(getattr(args, "overrides", []))
    first = load_scene(args.scene, sets)
    bell = first.bell is not None
    m = first.method
    method = (f"coupling {m.coupling}, remap {m.remap}, wall viscosity {m.wall_viscosity}, "
              f"wall gradient {m.wall_gradient}, pressure rows {m.pressure_rows}"
              + (f", drive {first.bell.drive}" if bell else ""))
    phases = Batch.PHASES
    what = ("one whole cycle" if bell else f"{args.steps} steps") + " after 3 warm-up steps"
    solver = [f"solver.name={args.solver}"] if getattr(args, "solver", None) else []
    print(f"benchmark: {Path(args.scene).name}, device {dev} ({dev.name}), {what}; {method}; "
          "ms per batch step by phase; set-up (grid, stroke tables, symbolic analysis) timed "
          "apart")
    short = {"placement": "place", "factor": "factor", "predictor": "predict",
             "pressure": "press", "solve": "solve", "projection": "project", "move": "move",
             "remap": "remap", "diagnostics": "diag"}
    print(f"{'grid':>9} {'B':>4} {'steps':>5} " + " ".join(f"{short[p]:>7}" for p in phases)
          + f" {'total':>8} {'launch':>6} {'cyc/s':>7} {'Mp-st/s':>8} {'s/cyc/cr':>8} "
            f"{'peak MB':>8} {'dev MB':>8} {'setup s':>7} solver")
    rows = []
    for n in sizes:
        base = load_scene(args.scene, sets + [f"domain.resolution=[{n},{n}]", "time.end=1e6"]
                          + solver)
        for count in batches:
            scenes = stroke_variants(base, count) if bell else [base] * count
            t0 = time.perf_counter()
            creatures = [creature_of(s) for s in scenes]
            report = []
            with wp.ScopedMemoryTracker("benchmark", print=False,
                                        report_func=report.append) as tracker:
                tracker.clear()
                batch = Batch(base, creatures, args.device, profile=True)
                setup = time.perf_counter() - t0
                used = device_used_mb(dev)
                for _ in range(3):
                    batch.step()
                used = max(used, device_used_mb(dev))
                batch.timer.reset()
                period = base.bell.t_cont + base.bell.t_exp if bell else None
                steps = max(round(period / c.dt) for c in creatures) if bell else args.steps
                t1 = time.perf_counter()
                for _ in range(steps):
                    batch.step()
                    used = max(used, device_used_mb(dev))
                wp.synchronize_device(dev)
                wall = time.perf_counter() - t1
                tracker.report()
            ms = {p: 1e3 * batch.timer.totals[p] / steps for p in phases}
            ran = np.minimum(batch.state.step_count.numpy(), [c.steps for c in creatures]) - 3
            cycles = sum(k * c.dt / period for k, c in zip(ran, creatures)) if bell else 0.0
            row = dict(grid=f"{n}x{n}", creatures=count, steps=steps, total_ms=1e3 * wall / steps,
                       launches=batch.launches,
                       creature_cycles_per_s=cycles / wall if bell else float("nan"),
                       particle_steps_per_s=int(ran.sum()) * batch.N / wall,
                       s_per_cycle_per_creature=wall / cycles if bell else float("nan"),
                       peak_mb=_peak_memory(report[0]), device_mb=used, setup_s=setup,
                       solver=batch.solver.name, **ms)
            if getattr(args, "graph", False):
                row.update(_graph_timings(batch, steps))
            rows.append(row)
            cyc = f"{row['creature_cycles_per_s']:>7.3f}" if bell else f"{'-':>7}"
            per = f"{row['s_per_cycle_per_creature']:>8.3f}" if bell else f"{'-':>8}"
            print(f"{row['grid']:>9} {count:>4} {steps:>5} "
                  + " ".join(f"{ms[p]:>7.2f}" for p in phases)
                  + f" {row['total_ms']:>8.2f} {row['launches']:>6} {cyc} "
                    f"{row['particle_steps_per_s'] / 1e6:>8.3f} {per} {row['peak_mb']:>8.1f} "
                    f"{used:>8.0f} {setup:>7.2f} {row['solver']}", flush=True)
            if "graph_ms" in row:
                print(f"{row['grid']:>9} {count:>4} {steps:>5} ms per step, no sync per phase: "
                      f"without graphs {row['eager_ms']:.2f}, with CUDA graphs "
                      f"{row['graph_ms']:.2f}", flush=True)
            del batch
    print("place: the body's contour, cut pairs, wall stencils, eq. 9's values; factor: the "
          "solver's "
          "numeric factorization (a bell's, every step); press: eq. 9's right sides and wall "
          "flux, the implicit body velocity, P; solve: the back-substitutions and residuals; "
          "project: eq. 8 and div u**; move: eqs. 10-12 force, the particles' move and "
          "reflection, wall samples; remap: hash grid, classification, MLS/Shepard onto the "
          "nodes; diag: energy, records, checks, the new state. cyc/s: creature-cycles per "
          "second; Mp-st/s: nodes x creature-steps per second, millions; peak MB: Warp's "
          "allocations of the batch (set-up included); dev MB: the most memory in use on the "
          "whole device (all processes, cuDSS's buffers included), sampled after set-up and "
          "after each step; solver: the pressure solver that ran.")
    if args.csv:
        write_csv(args.csv, rows)
        print(f"wrote {args.csv}")
    return 0
