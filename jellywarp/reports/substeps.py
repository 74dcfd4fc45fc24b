"""`jellywarp report substeps SCENE`: the paper's Table 1, time steps per cycle against wall time
and distance swum, sub-stepped and not (docs/design.md)."""

from pathlib import Path

import numpy as np

from jellywarp.devices import check_device
from jellywarp.reports.common import warm_up, write_csv
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene
from jellywarp.swim import kinematics_of, swim_time_step


def substeps_report(args) -> int:
    """`jellywarp report substeps SCENE`: the paper's Table 1, time steps per cycle against wall
    time and distance swum, sub-stepped as the scene asks and with one step per paper step."""
    base = load_scene(args.scene, args.overrides)
    if base.bell is None:
        raise SceneError(f"{args.scene}: the substeps report needs a scene with [bell]")
    try:
        counts = [int(s) for s in args.steps.split(",")]
    except ValueError:
        raise SceneError(f"--steps {args.steps}: expected integers like 6,10,14") from None
    check_device(args.device)
    period = base.bell.t_cont + base.bell.t_exp
    modes = (("sub-stepped", "true"), ("one step each", "false"))
    warm_up(args, base, max(base.domain.resolution))
    print(f"substeps: {base.name}, {base.domain.resolution[0]}x{base.domain.resolution[1]}, "
          f"{args.cycles} cycle(s), device {args.device}")
    print(f"{'steps/cycle':>11} {'mode':>14} {'sub-steps':>9} {'steps':>6} {'wall CFL':>8} "
          f"{'wall s':>8} {'distance m':>11}  stopped")
    rows = []
    for n in counts:
        for mode, auto in modes:
            scene = load_scene(args.scene, list(args.overrides) + [
                f"bell.steps_per_cycle={n}", f"bell.auto_substeps={auto}",
                f"time.end={args.cycles * period}"])
            _, substeps, wall_cfl = swim_time_step(scene, kinematics_of(scene.bell))
            summary, _ = run_scene(scene, None, device=args.device, progress=False)
            swim = summary.swim or {}
            row = dict(steps_per_cycle=n, mode=mode, substeps=substeps, steps=summary.steps,
                       wall_cfl=wall_cfl, wall_time=summary.wall_time,
                       distance=swim.get("distance", float("nan")) if not summary.error
                       else float("nan"), stopped=summary.error or "")
            rows.append(row)
            print(f"{n:>11} {mode:>14} {row['substeps']:>9} {row['steps']:>6} "
                  f"{row['wall_cfl']:>8.2f} {row['wall_time']:>8.1f} {row['distance']:>11.5f}  "
                  f"{row['stopped'][:70]}", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / f"substeps_{base.name}.csv", rows)
    import matplotlib   # heavy: matplotlib, only for the plot
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    for (mode, _), marker in zip(modes, "os"):
        sel = [r for r in rows if r["mode"] == mode and np.isfinite(r["distance"])]
        ax.plot([r["wall_time"] for r in sel], [r["distance"] for r in sel], marker + "-",
                label=mode)
        for r in sel:
            ax.annotate(str(r["steps_per_cycle"]), (r["wall_time"], r["distance"]),
                        textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel(f"distance after {args.cycles} cycle(s) [m]")
    ax.set_title(f"{base.name}: distance against wall time (labels: steps per cycle)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"substeps_{base.name}.png")
    plt.close(fig)
    print(f"wrote {out / f'substeps_{base.name}.csv'} and {out / f'substeps_{base.name}.png'}; "
          "a stopped row is the CFL check refusing a step whose wall or water moves too far")
    return 0
