"""`jellywarp sweep SCENE KEY=V1,V2,... [KEY=...]`: the cartesian product of the values as one
batch, one run.h5 per creature, a summary table (CSV and printed) and a plot of the fitness
over the swept values."""

import csv
import itertools
import tomllib
from pathlib import Path

import numpy as np

from jellywarp.devices import check_device
from jellywarp.run import check_batch, run_batch
from jellywarp.scene import SceneError, load_scene, toml_value


def parse_axis(text: str) -> tuple[str, list]:
    """``section.key=V1,V2,...`` -> (key, [values]). The values are read as the items of a TOML
    array (so lists like ``[0.1, 0.06],[0.1, 0.08]`` work), else as bare strings split on
    commas."""
    if "=" not in text:
        raise SceneError(f"sweep axis {text!r}: expected section.key=V1,V2,...")
    key, raw = (s.strip() for s in text.split("=", 1))
    if "." not in key:
        raise SceneError(f"sweep axis {text!r}: the key must name its section (section.key)")
    try:
        values = tomllib.loads(f"v = [{raw}]")["v"]
    except tomllib.TOMLDecodeError:
        values = [v.strip() for v in raw.split(",")]
    if not values or any(v == "" for v in values):
        raise SceneError(f"sweep axis {text!r}: no values (expected V1,V2,...)")
    return key, values


def sweep_scenes(scene_path, axes: list, overrides=()) -> tuple[list, list]:
    """The scenes of the cartesian product of ``axes`` [(key, values)], each checked; returns
    (scenes, the value tuple of each)."""
    combos = list(itertools.product(*[values for _, values in axes]))
    scenes = []
    for combo in combos:
        sets = [f"{key}={toml_value(v)}" for (key, _), v in zip(axes, combo)]
        scenes.append(load_scene(scene_path, list(overrides) + sets))
    return scenes, combos


def run_sweep(args) -> int:
    axes = [parse_axis(a) for a in args.axes]
    keys = [k for k, _ in axes]
    if len(set(keys)) != len(keys):
        raise SceneError(f"sweep: a key is given twice ({', '.join(keys)})")
    scenes, combos = sweep_scenes(args.scene, axes, args.overrides)
    if scenes[0].bell is None:
        raise SceneError(f"{args.scene}: a sweep runs creatures, the scene needs a [bell]")
    check_batch(scenes)   # a shared key that differs is refused here, before any work
    check_device(args.device)
    base = scenes[0].name
    out = Path(args.out) if args.out else Path("runs") / f"sweep_{base}"
    dirs = [out / f"{k:03d}" for k in range(len(scenes))]
    shape = " x ".join(str(len(values)) for _, values in axes)
    print(f"sweep: {base}, {len(scenes)} creature(s) in one batch ({shape} over "
          f"{', '.join(keys)}), device {args.device}")
    summaries, _ = run_batch(scenes, dirs, device=args.device, progress=not args.quiet,
                             label=f"sweep {base}")
    rows = []
    for k, (combo, s) in enumerate(zip(combos, summaries)):
        swim = s.swim or {}
        per = swim.get("distance_per_cycle", [])
        rows.append(dict(creature=k, dir=str(dirs[k]),
                         **{key: toml_value(v) for key, v in zip(keys, combo)},
                         distance=swim.get("distance", float("nan")),
                         distance_per_cycle=" ".join(f"{d:.6g}" for d in per),
                         bending_energy=swim.get("bending_energy", float("nan")),
                         energy_loss=swim.get("energy_loss", float("nan")),
                         fitness=swim.get("fitness", float("nan")),
                         status=f"stopped: {s.error}" if s.error else "done"))
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(_table(rows, keys))
    plot = _plot(rows, axes, out / "sweep.png", base)
    print(f"wrote {len(rows)} run.h5 under {out}, {out / 'sweep.csv'}"
          + (f" and {plot}" if plot else " (no plot: more than two swept keys)"))
    return 0


def _table(rows: list, keys: list) -> str:
    head = keys + ["distance mm", "per cycle mm", "E^b", "E^l J/m", "fitness", "status"]
    lines = []
    for r in rows:
        per = " ".join(f"{1e3 * float(d):.2f}" for d in r["distance_per_cycle"].split())
        lines.append([r[k] for k in keys] + [f"{1e3 * r['distance']:.3f}", per or "-",
                                             f"{r['bending_energy']:.4g}",
                                             f"{r['energy_loss']:.4g}", f"{r['fitness']:.5g}",
                                             r["status"][:60]])
    widths = [max(len(str(x)) for x in col) for col in zip(head, *lines)]
    fmt = lambda cells: "  ".join(str(c).rjust(w) for c, w in zip(cells, widths))
    return "\n".join([fmt(head)] + [fmt(line) for line in lines])


def _plot(rows: list, axes: list, path: Path, name: str):
    """Fitness over one swept key (a line) or two (a map); None for more."""
    if len(axes) > 2:
        return None
    import matplotlib   # heavy: matplotlib, only for the plot
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fitness = np.array([r["fitness"] for r in rows])
    labels = [[toml_value(v) for v in values] for _, values in axes]
    numeric = [all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
               for _, values in axes]
    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=110)
    if len(axes) == 1:
        key, values = axes[0]
        xs = np.array(values, dtype=float) if numeric[0] else np.arange(len(values))
        ax.plot(xs, fitness, "o-")
        if not numeric[0]:
            ax.set_xticks(xs, labels[0], rotation=20, fontsize=7)
        ax.set_xlabel(key)
        ax.set_ylabel("fitness (eq. 13)")
    else:
        (k0, v0), (k1, v1) = axes
        grid = fitness.reshape(len(v0), len(v1))
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_yticks(range(len(v0)), labels[0], fontsize=7)
        ax.set_xticks(range(len(v1)), labels[1], rotation=20, fontsize=7)
        ax.set_ylabel(k0)
        ax.set_xlabel(k1)
        for (i, j), f in np.ndenumerate(grid):
            ax.text(j, i, f"{f:.3g}", ha="center", va="center", fontsize=7, color="w")
        fig.colorbar(im, ax=ax, label="fitness (eq. 13)")
    ax.set_title(f"{name}: fitness over the sweep")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
