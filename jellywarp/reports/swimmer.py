"""`jellywarp report convergence BELL_SCENE`: the distance a bell swims in a cycle over
resolutions, extrapolated to h -> 0 by Richardson's method (docs/design.md)."""

import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from jellywarp.devices import check_device
from jellywarp.reports.common import (parse_settings, parse_sizes, square_resolution, warm_up,
                                      write_table)
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene


def richardson(h, q) -> dict:
    """Observed order p and extrapolated value q0 of q(h) = q0 + C h^p through the three finest
    grids (Roache's generalised Richardson extrapolation, any refinement ratios). Where those
    three do not fit that form, p and q0 are NaN and ``reason`` says why; else it is empty."""
    no_fit = lambda why: dict(order=float("nan"), value=float("nan"), reason=why)
    if len(h) < 3:
        return no_fit("fewer than three grids")
    order = np.argsort(h)
    (h1, h2, h3), (q1, q2, q3) = np.asarray(h, float)[order][:3], np.asarray(q, float)[order][:3]
    if not h1 < h2 < h3:
        return no_fit("the three finest grids are not three different spacings")
    d21, d32 = q2 - q1, q3 - q2
    if d21 == 0 or d32 / d21 <= 0:
        return no_fit("the three finest grids do not change monotonically")
    ratio = lambda p: (h3 ** p - h2 ** p) / (h2 ** p - h1 ** p) - d32 / d21   # rises with p
    lo, hi = 1e-3, 12.0
    if ratio(lo) >= 0:
        return no_fit("the change does not shrink as h does (observed order <= 0): the three "
                    "finest grids are not yet in the asymptotic range")
    if ratio(hi) <= 0:
        return no_fit("observed order above 12: the change collapses faster than any power of h")
    p = brentq(ratio, lo, hi, xtol=1e-12)
    q0 = q1 - d21 / (h2 ** p - h1 ** p) * h1 ** p
    return dict(order=float(p), value=float(q0), reason="")


def swimmer_convergence(args, base) -> int:
    """`jellywarp report convergence BELL_SCENE`: distance swum in the last of ``--cycles``
    cycles from rest at each resolution, for the scene's settings and the paper's (Shepard
    remap, continuum lambda): observed order, extrapolated distance, each grid's departure from
    it against wall time (table, CSV, PNG)."""
    sizes = parse_sizes(args.resolutions or "32,50,70,100")
    own = (base.method.remap, base.method.laplacian_lambda)
    settings = parse_settings(args.settings) if args.settings else list(dict.fromkeys(
        [own, ("shepard", "continuum")]))
    cycles = 1 if args.cycles is None else args.cycles
    if not 1 <= cycles <= 1000:
        raise SceneError(f"--cycles {cycles}: allowed range is 1 to 1000")
    check_device(args.device)
    period = base.bell.t_cont + base.bell.t_exp
    warm_up(args, base, min(sizes))
    rows = []
    for remap, lam in settings:
        for n in sizes:
            res = square_resolution(base, n)
            scene = load_scene(args.scene, list(args.overrides) + [
                f"method.remap={remap}", f"method.laplacian_lambda={lam}",
                f"domain.resolution={res}", f"time.end={cycles * period!r}"])
            t0 = time.perf_counter()
            summary, sim = run_scene(scene, None, device=args.device, progress=False)
            wall = time.perf_counter() - t0
            per = summary.swim["distance_per_cycle"] if summary.swim else []
            distance = float(per[cycles - 1]) if len(per) >= cycles and not summary.error \
                else float("nan")
            note = "" if summary.error or len(per) >= cycles else \
                f"no distance: the run ended before cycle {cycles} did (time.dt does not fill it)"
            rows.append(dict(remap=remap, laplacian_lambda=lam, nx=res[0], ny=res[1], h=sim.h,
                             steps=summary.steps, wall_time=wall, distance=distance,
                             distance_per_cycle=" ".join(f"{d:.6g}" for d in per),
                             substeps=summary.swim["substeps"] if summary.swim else 0,
                             max_solver_residual=summary.max_solver_residual,
                             stopped=summary.error or "", note=note))
            print(f"  {remap}/{lam} {res[0]}x{res[1]}: cycle {cycles} {1e3 * distance:.4f} mm, "
                  f"wall {wall:.1f} s" + (f", STOPPED: {summary.error}" if summary.error else ""),
                  flush=True)
    fits = {}
    for key in settings:
        sel = [r for r in rows if (r["remap"], r["laplacian_lambda"]) == key
               and np.isfinite(r["distance"])]
        fit = fits[key] = richardson([r["h"] for r in sel], [r["distance"] for r in sel])
        # against the extrapolated value, or where there is none the finest grid's
        fit["reference"] = fit["value"] if np.isfinite(fit["value"]) else \
            min(sel, key=lambda r: r["h"])["distance"] if sel else float("nan")
        for r in sel:
            r["departure"] = abs(r["distance"] / fit["reference"] - 1)
    lines = [f"swimmer convergence of {base.name}: distance swum in cycle {cycles} from rest "
             f"(device {args.device})",
             f"{'remap':8} {'lambda':10} {'grid':>9} {'steps':>6} {'sub':>4} {'wall s':>8} "
             f"{'distance mm':>11} {'|d/d0 - 1|':>10}"]
    for key in settings:
        for r in (r for r in rows if (r["remap"], r["laplacian_lambda"]) == key):
            dep = r.get("departure", float("nan"))
            lines.append(f"{r['remap']:8} {r['laplacian_lambda']:10} {r['nx']:>4}x{r['ny']:<4} "
                         f"{r['steps']:>6} {r['substeps']:>4} {r['wall_time']:>8.1f} "
                         f"{1e3 * r['distance']:>11.4f} "
                         + (f"{100 * dep:>9.2f}%" if np.isfinite(dep) else f"{'-':>10}")
                         + (f"  STOPPED: {r['stopped']}" if r["stopped"] else "")
                         + (f"  {r['note']}" if r["note"] else ""))
        fit = fits[key]
        lines.append(f"{'':8} {'':10} {'h -> 0':>9} " + (
            f"extrapolated {1e3 * fit['value']:.4f} mm, observed order {fit['order']:.2f} "
            "(three finest grids)" if not fit["reason"] else
            f"no extrapolation ({fit['reason']}); d0 is the finest grid's"))
    lines.append("d0: the value extrapolated to h -> 0 from the three finest grids, "
                 "d = d0 + C h^p, else the finest grid's; sub: sub-steps per paper step")
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"{base.name}_swim"
    write_table(out, name, text, rows, list(dict.fromkeys([*rows[0], "departure"])))
    _plot_swimmer_convergence(rows, settings, fits, cycles, base.name, out / f"{name}.png")
    print(f"wrote {out / (name + '.txt')}, .csv and .png")
    return 0


def _plot_swimmer_convergence(rows, settings, fits, cycles, name, path):
    import matplotlib   # heavy: matplotlib, only for the plot
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4), dpi=120)
    for key in settings:
        sel = [r for r in rows if (r["remap"], r["laplacian_lambda"]) == key
               and np.isfinite(r["distance"])]
        fit = fits[key]
        label = f"{key[0]}, {key[1]} lambda"
        line, = right.plot([r["h"] * 1e3 for r in sel], [r["distance"] * 1e3 for r in sel],
                           "o-", label=label)
        if not fit["reason"]:
            right.axhline(fit["value"] * 1e3, ls="--", color=line.get_color(), lw=0.8,
                          label=f"extrapolated {fit['value'] * 1e3:.3f} mm (order "
                                f"{fit['order']:.2f})")
        pts = [r for r in sel if r["departure"] > 0]
        left.loglog([r["wall_time"] for r in pts], [r["departure"] for r in pts], "o-",
                    color=line.get_color(), label=label + (
                        "" if not fit["reason"] else ", against its finest grid"))
        for r in pts:
            left.annotate(f"{r['nx']}x{r['ny']}", (r["wall_time"], r["departure"]),
                          fontsize=7, textcoords="offset points", xytext=(4, 4))
    left.set_xlabel("wall time [s]")
    left.set_ylabel("|d / d0 - 1|")
    left.set_title(f"{name}: error against run time\n(d0 extrapolated, else the finest grid's d)",
                   fontsize=10)
    left.xaxis.set_minor_formatter(plt.NullFormatter())
    left.grid(True, which="both", alpha=0.3)
    right.set_xlabel("node spacing h [mm]")
    right.set_ylabel(f"distance in cycle {cycles} [mm]")
    right.set_title("distance per cycle against spacing")
    right.set_xlim(left=0)
    right.grid(True, alpha=0.3)
    for ax in (left, right):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
