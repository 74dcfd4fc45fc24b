"""`jellywarp report convergence SCENE` of a validation scene: its error against the wall time
over resolutions and settings (docs/design.md); a [bell] scene goes to the swimmer's convergence
(jellywarp.reports.swimmer)."""

import time
from pathlib import Path

import numpy as np

from jellywarp.devices import check_device
from jellywarp.reports.common import (parse_settings, parse_sizes, square_resolution, warm_up,
                                      write_table)
from jellywarp.reports.swimmer import swimmer_convergence
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene
from jellywarp.validation import ModeAmplitude, measure


def convergence_report(args) -> int:
    """`jellywarp report convergence SCENE`: table, CSV and PNG of error against wall time."""
    base = load_scene(args.scene, args.overrides)
    if base.bell is not None:
        return swimmer_convergence(args, base)
    if args.cycles is not None:
        raise SceneError("--cycles: only for a [bell] scene")
    if base.validation.reference in ("none", "still_water"):
        raise SceneError(f"validation.reference = {base.validation.reference!r}: the convergence "
                         "report needs taylor_green, poiseuille or ghia")
    sizes = parse_sizes(args.resolutions or "32,64,100")
    settings = parse_settings(args.settings or "all")
    check_device(args.device)
    metric = "max_dev" if base.validation.reference == "ghia" else "l2"
    warm_up(args, base, min(sizes))
    rows = []
    for remap, lam in settings:
        for n in sizes:
            res = square_resolution(base, n)
            scene = load_scene(args.scene, list(args.overrides) + [
                f"method.remap={remap}", f"method.laplacian_lambda={lam}",
                f"domain.resolution={res}"])
            tracker = ModeAmplitude(scene) if scene.validation.reference == "taylor_green" else None
            ratios = []

            def on_step(sim, record):
                if tracker:
                    tracker(sim, record)
                if record.max_divergence_before > 0:
                    ratios.append(record.max_divergence / record.max_divergence_before)

            t0 = time.perf_counter()
            summary, sim = run_scene(scene, None, device=args.device, progress=False,
                                     on_step=on_step)
            wall = time.perf_counter() - t0
            m = measure(scene, sim, tracker)
            row = dict(remap=remap, laplacian_lambda=lam, nx=res[0], ny=res[1], h=sim.h,
                       steps=summary.steps, wall_time=wall, error=m[metric],
                       nu_effective=m.get("nu_effective", float("nan")),
                       decay_error=m.get("decay_error", float("nan")),
                       divergence_ratio=float(np.median(ratios)) if ratios else float("nan"),
                       stopped=summary.error or "")
            rows.append(row)
            print(f"  {remap}/{lam} {res[0]}x{res[1]}: {metric} {m[metric]:.4g}, wall {wall:.1f} s"
                  + (f", STOPPED: {summary.error}" if summary.error else ""), flush=True)

    orders = {}
    for remap, lam in settings:
        sel = [r for r in rows if r["remap"] == remap and r["laplacian_lambda"] == lam
               and np.isfinite(r["error"]) and r["error"] > 0]
        if len(sel) >= 2:
            orders[(remap, lam)] = float(np.polyfit(np.log([r["h"] for r in sel]),
                                                    np.log([r["error"] for r in sel]), 1)[0])
    nu = base.fluid.viscosity
    lines = [f"convergence of {base.name} ({metric}; reference {base.validation.reference}; "
             f"nu = {nu:g} m^2/s; device {args.device})",
             f"{'remap':8} {'lambda':10} {'grid':>9} {'steps':>6} {'wall s':>8} {metric:>10} "
             f"{'nu_eff/nu':>10} {'decay err':>10} {'div ratio':>9} {'order':>6}"]
    def num(v, fmt, width):
        return f"{v:{fmt}}".rjust(width) if np.isfinite(v) else "-".rjust(width)

    for r in rows:
        order = orders.get((r["remap"], r["laplacian_lambda"]), float("nan"))
        lines.append(f"{r['remap']:8} {r['laplacian_lambda']:10} {r['nx']:>4}x{r['ny']:<4} "
                     f"{r['steps']:>6} {r['wall_time']:>8.1f} {r['error']:>10.4g} "
                     f"{num(r['nu_effective'] / nu if nu > 0 else np.nan, '.3f', 10)} "
                     f"{num(100 * r['decay_error'], '.2f', 9)}% "
                     f"{num(r['divergence_ratio'], '.3f', 9)} {num(order, '.2f', 6)}")
    lines.append("nu_eff/nu: effective over set viscosity (from the decay rate or the fitted "
                 "profile); div ratio: median over steps of max|div u**| / max|div u*|; order: "
                 "slope of log error against log h")
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_table(out, base.name, text, rows)
    _plot_convergence(rows, settings, orders, metric, base.name, out / f"{base.name}.png")
    print(f"wrote {out / (base.name + '.txt')}, .csv and .png")
    return 0


def _plot_convergence(rows, settings, orders, metric, name, path):
    import matplotlib   # heavy: matplotlib, only for the plot
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    for remap, lam in settings:
        sel = [r for r in rows if r["remap"] == remap and r["laplacian_lambda"] == lam]
        order = orders.get((remap, lam))
        label = f"{remap}, {lam} lambda" + (f" (order {order:.2f})" if order is not None else "")
        ax.loglog([r["wall_time"] for r in sel], [r["error"] for r in sel], "o-", label=label)
        for r in sel:
            ax.annotate(f"{r['nx']}x{r['ny']}", (r["wall_time"], r["error"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel({"l2": "relative L2 velocity error", "max_dev":
                   "max deviation from Ghia et al. [lid speed]"}[metric])
    ax.set_title(f"{name}: error against run time")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
