"""`jellywarp report evolution DIR...`: evolutions compared, best fitness against creatures
evaluated, GA against CMA-ES (docs/design.md)."""

from pathlib import Path

import h5py
import numpy as np

from jellywarp.reports.common import write_table
from jellywarp.scene import SceneError


def evolution_report(args) -> int:
    """`jellywarp report evolution DIR...`: the evolutions (evolve.h5) found under the folders,
    best fitness so far against creatures evaluated, one line per run and the mean per optimizer
    (GA against CMA-ES at equal evaluations); a table, a CSV and a PNG."""
    runs = sorted({p for d in args.dirs for p in Path(d).rglob("evolve.h5")})
    if not runs:
        raise SceneError(f"no evolve.h5 under {', '.join(map(str, args.dirs))}")
    rows, curves = [], []
    for path in runs:
        with h5py.File(path, "r") as f:
            fitness = f["creatures/fitness"][:]
            c = f["creatures"]
            k = int(np.argmax(np.where(np.isfinite(fitness), fitness, -np.inf)))
            row = dict(run=str(path.parent), optimizer=f.attrs["optimizer"],
                       seed=int(f.attrs["seed"]), normalise=f.attrs["fitness.normalise"],
                       generations=int(f.attrs["generations_done"]), evaluations=len(fitness),
                       converged=bool(f.attrs["converged"]), best_fitness=float(fitness[k]),
                       best_raw_fitness=float(c["raw_fitness"][k]),
                       best_distance=float(c["distance"][k]),
                       best_bending_energy=float(c["bending_energy"][k]),
                       best_energy_loss=float(c["energy_loss"][k]),
                       initial_fitness=float(f["initial"].attrs["fitness"]))
            gen = {k: f["generations"][k][:] for k in ("generation", "best", "mean", "worst")}
        rows.append(row)
        best_so_far = np.maximum.accumulate(np.where(np.isfinite(fitness), fitness, -np.inf))
        curves.append((row, np.arange(1, len(fitness) + 1), best_so_far, gen))
    out = Path(args.out) if args.out else Path(args.dirs[0])
    out.mkdir(parents=True, exist_ok=True)
    head = (f"{'optimizer':9} {'seed':>4} {'gens':>4} {'evals':>5} {'conv':>4} {'best':>10} "
            f"{'raw':>10} {'D mm':>8} {'E^b':>8} {'E^l J/m':>9} {'initial':>8}  run")
    lines = [head] + [f"{r['optimizer']:9} {r['seed']:>4} {r['generations']:>4} "
                      f"{r['evaluations']:>5} {'yes' if r['converged'] else 'no':>4} "
                      f"{r['best_fitness']:>10.5g} {r['best_raw_fitness']:>10.4g} "
                      f"{1e3 * r['best_distance']:>8.3f} {r['best_bending_energy']:>8.4g} "
                      f"{r['best_energy_loss']:>9.3g} {r['initial_fitness']:>8.4g}  {r['run']}"
                      for r in rows]
    text = "\n".join(lines)
    print(text)
    write_table(out, "evolution", text, rows)
    import matplotlib   # heavy: matplotlib, only for the plot
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12.0, 4.6), dpi=110)
    colours = {"ga": "C0", "cmaes": "C3"}
    finite = lambda y: np.where(np.isfinite(y), y, np.nan)
    for optimizer in sorted({r["optimizer"] for r in rows}):
        colour = colours.get(optimizer, "k")
        mine = [(x, y, g) for r, x, y, g in curves if r["optimizer"] == optimizer]
        for x, y, _ in mine:
            ax.step(x, finite(y), where="post", color=colour, alpha=0.35, linewidth=1)
        n = min(len(x) for x, _, _ in mine)
        mean = np.mean([y[:n] for _, y, _ in mine], axis=0)
        ax.step(np.arange(1, n + 1), finite(mean), where="post", color=colour, linewidth=2.2,
                label=f"{optimizer}, mean of {len(mine)} run(s)")
        n = min(len(g["generation"]) for _, _, g in mine)
        for key, style in (("best", "-"), ("mean", "--"), ("worst", ":")):
            values = np.mean([finite(g[key][:n]) for _, _, g in mine], axis=0)
            ax2.plot(mine[0][2]["generation"][:n], values, style, color=colour,
                     label=f"{optimizer}: {key}")
    ax.set_xlabel("creatures evaluated")
    ax.set_ylabel("best fitness so far (eq. 13)")
    ax.set_title("best fitness against evaluations (thin: each run)")
    ax.grid(alpha=0.3)
    ax.legend()
    ax2.set_xlabel("generation")
    ax2.set_ylabel("the population's fitness (eq. 13)")
    ax2.set_title("best, mean and worst of the population (mean over runs)")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "evolution.png")
    plt.close(fig)
    print(f"wrote {out / 'evolution.txt'}, .csv and .png")
    return 0
