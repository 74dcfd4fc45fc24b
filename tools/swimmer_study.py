"""The swimmer's resolution study read back from finished runs (issue 18, item 5).

    python tools/swimmer_study.py RUN_DIR [RUN_DIR ...] [--cycles 6-10] [--csv F] [--png F]

Each RUN_DIR holds the run.h5 of one complete `jellywarp run` of a bell scene; the runs differ
in their grid (and may in their step or their inactive band), not in the viscosity or the
projection. For each run: the node spacing h, the band, the distance per cycle, its mean over
``--cycles``, the change from the run above relative to this one, the growth (the slope of a
line through the distance per cycle of cycles 2 and later), max over the steps of
max|div u**| h / U (U the wall's largest normal speed plus the bell's largest speed, as
`report coupling` measures it), the worst solve residual and the wall time. Through the three
finest runs, where they share one band: the observed order, the Richardson value and a grid
convergence index 1.25 |q_finest - q_0| as its error bar (Roache).
"""

import argparse
import csv
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np

from jellywarp.reports.swimmer import richardson
from jellywarp.scene import SceneError
from jellywarp.scene.loader import stored_scene
from jellywarp.swim import kinematics_of


def read_run(run_dir: Path, first: int, last: int) -> dict:
    """One run's row: h, the settings that vary in a study, distance per cycle and the rest."""
    path = run_dir / "run.h5"
    if not path.is_file():
        sys.exit(f"{run_dir}: no run.h5 (run `jellywarp run ... --out {run_dir}` first)")
    with h5py.File(path, "r") as f:
        try:
            scene = stored_scene(tomllib.loads(f.attrs["scene"]))
        except SceneError as err:
            sys.exit(f"{path}: its scene is refused by this version of jellywarp: {err}")
        if scene.bell is None:
            sys.exit(f"{path}: not a bell run")
        per_cycle = np.asarray(f.attrs["distance_per_cycle"], float)
        body_v = f["steps/body_v"][:]
        divergence = f["steps/max_divergence"][:]
        row = dict(run=str(run_dir), residual=float(f.attrs["max_solver_residual"]),
                   wall_time=float(f.attrs["wall_time"]), steps=int(f.attrs["steps"]),
                   stopped=str(f.attrs["stopped"]))
    if row["stopped"]:
        sys.exit(f"{path}: the run stopped early ({row['stopped']}); finish it with --resume")
    if len(per_cycle) < last:
        sys.exit(f"{path}: {len(per_cycle)} cycles swum, --cycles asks for {first}-{last}")
    h = scene.domain.size[0] / scene.domain.resolution[0]
    speed = kinematics_of(scene.bell).max_normal_speed() + np.abs(body_v).max()
    cycles = np.arange(1, len(per_cycle) + 1)
    growth = np.polyfit(cycles[1:], per_cycle[1:], 1)[0] if len(per_cycle) > 2 else np.nan
    row.update(h=h, nodes="x".join(map(str, scene.domain.resolution)),
               viscosity=scene.fluid.viscosity, projection=scene.method.projection,
               band=scene.method.inactive_band, growth=float(growth),
               per_cycle=per_cycle, mean=float(per_cycle[first - 1:last].mean()),
               divergence=float(divergence.max() * h / speed))
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--cycles", default="6-10", help="the cycles averaged, FIRST-LAST")
    parser.add_argument("--csv", type=Path)
    parser.add_argument("--png", type=Path)
    args = parser.parse_args(argv)
    try:
        first, last = (int(c) for c in args.cycles.split("-"))
    except ValueError:
        parser.error(f"--cycles {args.cycles}: expected FIRST-LAST, e.g. 6-10")
    if not 1 <= first <= last:
        parser.error(f"--cycles {args.cycles}: expected 1 <= FIRST <= LAST")
    rows = sorted((read_run(r, first, last) for r in args.runs),
                  key=lambda r: (-r["h"], r["band"]))
    varying = {k for k in ("viscosity", "projection") if len({r[k] for r in rows}) > 1}
    if varying:
        sys.exit(f"the runs differ in {', '.join(sorted(varying))}: a study compares grids only")
    print(f"nu = {rows[0]['viscosity']:g} m^2/s, method.projection = {rows[0]['projection']}, "
          f"distance per cycle [mm], mean of cycles {first}-{last}")
    print(f"{'h [mm]':>7} {'band':>6} {'nodes':>9} {'mean':>7} {'change':>7} {'growth':>7} "
          f"{'div h/U':>8} {'residual':>9} {'wall [s]':>9}  cycles 1-{len(rows[0]['per_cycle'])}")
    for k, r in enumerate(rows):
        r["change"] = (rows[k - 1]["mean"] - r["mean"]) / r["mean"] if k else float("nan")
        cycles = ", ".join(f"{1e3 * d:.2f}" for d in r["per_cycle"])
        print(f"{1e3 * r['h']:7.3f} {r['band']:6.3g} {r['nodes']:>9} {1e3 * r['mean']:7.3f} "
              f"{100 * r['change']:6.1f}% {1e3 * r['growth']:+7.3f} {r['divergence']:8.3f} "
              f"{r['residual']:9.2e} {r['wall_time']:9.0f}  {cycles}")
    print("band: method.inactive_band [node spacings]; growth: the slope of a line through the "
          "distance per cycle of cycles 2 and later [mm a cycle, per cycle]")
    if len({r["band"] for r in rows}) > 1:
        fit = dict(order=float("nan"), value=float("nan"),
                   reason="the runs differ in method.inactive_band: no value across them")
    else:
        fit = richardson([r["h"] for r in rows], [r["mean"] for r in rows])
    if fit["reason"]:
        print(f"Richardson: {fit['reason']}")
    else:
        gci = 1.25 * abs(rows[-1]["mean"] - fit["value"])
        print(f"Richardson through the three finest: observed order {fit['order']:.2f}, "
              f"value {1e3 * fit['value']:.3f} +- {1e3 * gci:.3f} mm a cycle (GCI)")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(["h_m", "inactive_band", "nodes", "mean_m", "change",
                          "growth_m_per_cycle", "divergence_h_over_U", "residual",
                          "wall_time_s", "steps"] + [f"cycle_{c + 1}_m"
                                                     for c in range(len(rows[0]["per_cycle"]))])
            for r in rows:
                out.writerow([r["h"], r["band"], r["nodes"], r["mean"], r["change"],
                              r["growth"], r["divergence"], r["residual"], r["wall_time"],
                              r["steps"], *r["per_cycle"]])
        print(f"wrote {args.csv}")
    if args.png:
        plot(rows, fit, first, last, args.png)
        print(f"wrote {args.png}")
    return 0


def plot(rows, fit, first, last, path):
    """Distance per cycle against the cycle for each grid, and the mean against h."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for r in rows:
        cycles = np.arange(1, len(r["per_cycle"]) + 1)
        left.plot(cycles, 1e3 * r["per_cycle"], "o-", ms=3, label=f"h = {1e3 * r['h']:.2f} mm")
    left.axvspan(first - 0.5, last + 0.5, color="0.9")
    left.set(xlabel="cycle", ylabel="distance per cycle [mm]")
    left.legend()
    h = np.array([r["h"] for r in rows])
    right.plot(1e3 * h, [1e3 * r["mean"] for r in rows], "o-", label="measured")
    if not fit["reason"]:
        fine = np.linspace(0, h.max(), 50)
        c = (rows[-1]["mean"] - fit["value"]) / rows[-1]["h"] ** fit["order"]
        right.plot(1e3 * fine, 1e3 * (fit["value"] + c * fine ** fit["order"]), "--",
                   label=f"q0 + C h^{fit['order']:.2f}")
    right.set(xlabel="h [mm]", ylabel=f"mean of cycles {first}-{last} [mm]", xlim=(0, None))
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
