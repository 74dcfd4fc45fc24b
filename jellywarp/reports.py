"""Reports that run a scene many times: convergence (error against wall time) and the benchmark."""

import csv
import time
from pathlib import Path

import numpy as np

from jellywarp.scene import SceneError, load_scene

SETTINGS = (("mls2", "lattice"), ("mls2", "continuum"), ("shepard", "lattice"),
            ("shepard", "continuum"))


def _resolution(scene, n: int) -> list[int]:
    """n nodes along the longer side, square cells."""
    sx, sy = scene.domain.size
    long = max(sx, sy)
    return [max(4, round(n * sx / long)), max(4, round(n * sy / long))]


def _settings(text: str):
    if text == "all":
        return SETTINGS
    out = []
    for item in text.split(","):
        remap, _, lam = item.partition("/")
        if (remap, lam) not in SETTINGS:
            raise SceneError(f"--settings {item}: expected remap/lambda with remap in mls2, "
                             "shepard and lambda in lattice, continuum")
        out.append((remap, lam))
    return out


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",")]
    except ValueError:
        raise SceneError(f"--resolutions {text}: expected integers like 32,64,100") from None
    if min(sizes) < 4 or len(set(sizes)) != len(sizes):
        raise SceneError(f"--resolutions {text}: distinct node counts of at least 4")
    return sizes


def _warm_up(args, base, n: int) -> None:
    """One untimed step of the scene (``base``, as read) at n nodes along its longer side, so
    that Warp's kernel compilation (seconds on a fresh cache) is not charged to the first timed
    run."""
    from jellywarp.run import run_scene
    scene = load_scene(args.scene, list(args.overrides) + [
        f"domain.resolution={_resolution(base, n)}", "time.end=1e-12"])
    run_scene(scene, None, device=args.device, progress=False)


def convergence_report(args) -> int:
    """`jellywarp report convergence SCENE`: table, CSV and PNG of error against wall time."""
    from jellywarp.devices import check_device
    from jellywarp.run import run_scene
    from jellywarp.validation import ModeAmplitude, measure

    base = load_scene(args.scene, args.overrides)
    if base.bell is not None:
        return swimmer_convergence(args, base)
    if args.cycles is not None:
        raise SceneError("--cycles: only for a [bell] scene")
    if base.validation.reference in ("none", "still_water"):
        raise SceneError(f"validation.reference = {base.validation.reference!r}: the convergence "
                         "report needs taylor_green, poiseuille or ghia")
    sizes = _sizes(args.resolutions or "32,64,100")
    settings = _settings(args.settings or "all")
    check_device(args.device)
    metric = "max_dev" if base.validation.reference == "ghia" else "l2"
    _warm_up(args, base, min(sizes))
    rows = []
    for remap, lam in settings:
        for n in sizes:
            res = _resolution(base, n)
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
    (out / f"{base.name}.txt").write_text(text + "\n")
    with open(out / f"{base.name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    _plot_convergence(rows, settings, orders, metric, base.name, out / f"{base.name}.png")
    print(f"wrote {out / (base.name + '.txt')}, .csv and .png")
    return 0


def _plot_convergence(rows, settings, orders, metric, name, path):
    import matplotlib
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


def richardson(h, q) -> dict:
    """Observed order p and extrapolated value q0 of q(h) = q0 + C h^p through the three finest
    grids (Roache's generalised Richardson extrapolation, any refinement ratios). Where those
    three do not fit that form, p and q0 are NaN and ``reason`` says why; else it is empty."""
    from scipy.optimize import brentq
    no_fit = lambda why: dict(order=float("nan"), value=float("nan"), reason=why)
    if len(h) < 3:
        return no_fit("fewer than three grids")
    order = np.argsort(h)
    (h1, h2, h3), (q1, q2, q3) = np.asarray(h, float)[order][:3], np.asarray(q, float)[order][:3]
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
    from jellywarp.devices import check_device
    from jellywarp.run import run_scene

    sizes = _sizes(args.resolutions or "32,50,70,100")
    own = (base.method.remap, base.method.laplacian_lambda)
    settings = _settings(args.settings) if args.settings else list(dict.fromkeys(
        [own, ("shepard", "continuum")]))
    cycles = 1 if args.cycles is None else args.cycles
    if not 1 <= cycles <= 1000:
        raise SceneError(f"--cycles {cycles}: allowed range is 1 to 1000")
    check_device(args.device)
    period = base.bell.t_cont + base.bell.t_exp
    _warm_up(args, base, min(sizes))
    rows = []
    for remap, lam in settings:
        for n in sizes:
            res = _resolution(base, n)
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
    (out / f"{name}.txt").write_text(text + "\n")
    with open(out / f"{name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(dict.fromkeys([*rows[0], "departure"])),
                           restval="")
        w.writeheader()
        w.writerows(rows)
    _plot_swimmer_convergence(rows, settings, fits, cycles, base.name, out / f"{name}.png")
    print(f"wrote {out / (name + '.txt')}, .csv and .png")
    return 0


def _plot_swimmer_convergence(rows, settings, fits, cycles, name, path):
    import matplotlib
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


def stroke_variants(scene, count: int) -> list:
    """``count`` copies of a bell scene whose strokes differ: the contracted control points
    moved toward their rest places by factors from 0.9 to 1.1 of the scene's displacement."""
    from jellywarp.scene import with_value
    b = scene.bell
    factors = np.linspace(0.9, 1.1, count) if count > 1 else [1.0]
    q, d = np.array(b.rest_controls), np.array(b.contracted_controls)
    return [with_value(scene, "bell.contracted_controls", (q + f * (d - q)).tolist())
            for f in factors]


def _peak_memory(report: str) -> float:
    """The largest 'Peak usage' of a Warp allocation report [MB]."""
    import re
    peak = report.split("Peak usage:")[1].split("Live allocations:")[0]
    units = {"B": 1e-6, "KB": 1e-3, "MB": 1.0, "GB": 1e3}
    found = [float(v) * units[u] for v, u in re.findall(r"([0-9.]+) (B|KB|MB|GB)", peak)]
    return max(found) if found else 0.0


def benchmark(args) -> int:
    """`jellywarp benchmark [--scene SCENE] [--batch 1,4,16]`: a batch of B creatures (whose
    strokes differ, in a bell scene) per grid size: ms per batch step by phase, kernel
    launches per step, creature-cycles and particle-steps per second, peak Warp memory."""
    import warp as wp
    from jellywarp.batch import Batch
    from jellywarp.devices import check_device
    from jellywarp.run import creature_of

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
    bell = load_scene(args.scene).bell is not None
    phases = Batch.PHASES
    what = ("one whole cycle" if bell else f"{args.steps} steps") + " after 3 warm-up steps"
    print(f"benchmark: {Path(args.scene).name}, device {dev} ({dev.name}), {what}; ms per batch "
          "step by phase; set-up (grid, stroke tables, symbolic analysis) timed apart")
    short = {"placement": "place", "factor": "factor", "predictor": "predict",
             "pressure": "press", "solve": "solve", "projection": "project", "move": "move",
             "remap": "remap", "diagnostics": "diag"}
    print(f"{'grid':>9} {'B':>4} {'steps':>5} " + " ".join(f"{short[p]:>7}" for p in phases)
          + f" {'total':>8} {'launch':>6} {'cyc/s':>7} {'Mp-st/s':>8} {'s/cyc/cr':>8} "
            f"{'peak MB':>8} {'setup s':>7}")
    rows = []
    for n in sizes:
        base = load_scene(args.scene, [f"domain.resolution=[{n},{n}]", "time.end=1e6"])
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
                for _ in range(3):
                    batch.step()
                for k in batch.timings:
                    batch.timings[k] = 0.0
                period = base.bell.t_cont + base.bell.t_exp if bell else None
                steps = max(round(period / c.dt) for c in creatures) if bell else args.steps
                t1 = time.perf_counter()
                for _ in range(steps):
                    batch.step()
                wp.synchronize_device(dev)
                wall = time.perf_counter() - t1
                tracker.report()
            ms = {p: 1e3 * batch.timings[p] / steps for p in phases}
            ran = np.minimum(batch.step_count.numpy(), [c.steps for c in creatures]) - 3
            cycles = sum(k * c.dt / period for k, c in zip(ran, creatures)) if bell else 0.0
            row = dict(grid=f"{n}x{n}", creatures=count, steps=steps, total_ms=1e3 * wall / steps,
                       launches=batch.launches,
                       creature_cycles_per_s=cycles / wall if bell else float("nan"),
                       particle_steps_per_s=int(ran.sum()) * batch.N / wall,
                       s_per_cycle_per_creature=wall / cycles if bell else float("nan"),
                       peak_mb=_peak_memory(report[0]), setup_s=setup, **ms)
            rows.append(row)
            cyc = f"{row['creature_cycles_per_s']:>7.3f}" if bell else f"{'-':>7}"
            per = f"{row['s_per_cycle_per_creature']:>8.3f}" if bell else f"{'-':>8}"
            print(f"{row['grid']:>9} {count:>4} {steps:>5} "
                  + " ".join(f"{ms[p]:>7.2f}" for p in phases)
                  + f" {row['total_ms']:>8.2f} {row['launches']:>6} {cyc} "
                    f"{row['particle_steps_per_s'] / 1e6:>8.3f} {per} {row['peak_mb']:>8.1f} "
                    f"{setup:>7.2f}", flush=True)
    print("place: the body's contour, cut pairs, wall stencils, eq. 9's values; factor: UMFPACK's "
          "numeric factorization (a bell's, every step); press: eq. 9's right sides and wall "
          "flux, the implicit body velocity, P; solve: the back-substitutions and residuals; "
          "project: eq. 8 and div u**; move: eqs. 10-12 force, the particles' move and "
          "reflection, wall samples; remap: hash grid, classification, MLS/Shepard onto the "
          "nodes; diag: energy, records, checks, the new state. cyc/s: creature-cycles per "
          "second; Mp-st/s: nodes x creature-steps per second, millions; peak MB: Warp's "
          "allocations of the batch (set-up included).")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.csv}")
    return 0


def substeps_report(args) -> int:
    """`jellywarp report substeps SCENE`: the paper's Table 1, time steps per cycle against wall
    time and distance swum, sub-stepped as the scene asks and with one step per paper step."""
    from jellywarp.swim import kinematics_of
    from jellywarp.devices import check_device
    from jellywarp.run import run_scene
    from jellywarp.swim import swim_time_step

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
    _warm_up(args, base, max(base.domain.resolution))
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
    with open(out / f"substeps_{base.name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    import matplotlib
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


def render_benchmark(args) -> int:
    """`jellywarp benchmark --render RUN.h5`: frames per second of the ray tracer on one frame of
    the run (the bell in mid-contraction), for each samples-per-pixel count."""
    import h5py
    import warp as wp
    from jellywarp.devices import check_device
    from jellywarp.mesh import bell_mesh
    from jellywarp.render import Camera, render_mesh, run_settings

    check_device(args.device)
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
        spps = [int(s) for s in args.spp.split(",")]
    except ValueError:
        raise SceneError(f"--resolution {args.resolution} --spp {args.spp}: expected e.g. "
                         "1280x720 and 1,16") from None
    scene, settings = run_settings(args.render)
    axis = scene["bell"]["position"][0]
    period = scene["bell"]["t_cont"] + scene["bell"]["t_exp"]
    with h5py.File(args.render, "r") as f:
        times = f["frames/time"][:]
        k = int(np.argmin(np.abs(times % period - 0.5 * scene["bell"]["t_cont"])))
        contour = f["frames/bell/contour"][k]
    t0 = time.perf_counter()
    verts, tris = bell_mesh(contour, axis, settings.segments)
    mesh_ms = 1e3 * (time.perf_counter() - t0)
    centre = [axis, 0.5 * (contour[:, 1].min() + contour[:, 1].max()), 0.0]
    camera = Camera.around(centre, settings, width, height)
    dev = wp.get_device(args.device)
    print(f"render benchmark: {args.render}, frame {k} (t = {times[k]:.3g} s), {width}x{height},"
          f" {len(tris)} triangles (mesh built in {mesh_ms:.1f} ms), max depth "
          f"{settings.max_depth}, device {dev} ({dev.name})")
    print(f"{'spp':>5} {'frames':>6} {'s/frame':>9} {'frames/s':>9} {'Mrays/s':>8}")
    render_mesh(verts, tris, camera, settings, (axis, 0, 0), spp=1, device=args.device)  # compile
    for spp in spps:
        repeats = 1
        while True:
            wp.synchronize_device(dev)
            t0 = time.perf_counter()
            for _ in range(repeats):
                render_mesh(verts, tris, camera, settings, (axis, 0, 0), spp=spp,
                            device=args.device)
            wp.synchronize_device(dev)
            wall = time.perf_counter() - t0
            if wall > 1.0 or repeats >= 64:
                break
            repeats *= 4
        per = wall / repeats
        print(f"{spp:>5} {repeats:>6} {per:>9.4f} {1 / per:>9.2f} "
              f"{width * height * spp / per / 1e6:>8.2f}", flush=True)
    print("per frame: the upload of the mesh, its BVH build, the kernel and the image's copy "
          "back (PNG writing excluded); Mrays/s counts camera samples")
    return 0


def evolution_report(args) -> int:
    """`jellywarp report evolution DIR...`: the evolutions (evolve.h5) found under the folders,
    best fitness so far against creatures evaluated, one line per run and the mean per optimizer
    (GA against CMA-ES at equal evaluations); a table, a CSV and a PNG."""
    import h5py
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
    (out / "evolution.txt").write_text(text + "\n")
    with open(out / "evolution.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib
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


VERDICTS = ("stable", "stopped", "refused", "unstable")
LIMITS = dict(kinetic_energy=1.0, divergence_ratio=1.0, residual=1e-9)


def stability_cases(folder: Path) -> list[dict]:
    """The scene files of a stability catalogue, each with the verdict its comment expects
    (a line ``# Expected: stable|stopped|refused``) and what it stresses."""
    cases = []
    for path in sorted(Path(folder).glob("*.toml")):
        text = path.read_text()
        expected = [line.split(":", 1)[1].strip() for line in text.splitlines()
                    if line.lower().startswith("# expected:")]
        stresses = " ".join(line[1:].strip() for line in text.splitlines()
                            if line.startswith("#") and not line.lower().startswith("# expected"))
        if len(expected) != 1 or expected[0] not in VERDICTS[:3]:
            raise SceneError(f"{path}: a stability case needs one line '# Expected: stable', "
                             "'stopped' or 'refused'")
        cases.append(dict(path=path, expected=expected[0],
                          stresses=stresses.removeprefix("Stresses: ")))
    if not cases:
        raise SceneError(f"no stability cases (*.toml) in {folder}")
    return cases


def judge(path: Path, device: str = "cpu") -> dict:
    """One case's verdict: refused (before any work, the key named), stopped (a check stopped
    it, the cause named), stable (it ran to its end with the kinetic energy at most that of
    the whole box at the scene's velocity scale, the median divergence ratio after/before the
    projection at most 1, every solve's residual at most 1e-9, no particle left inside a body,
    and without viscosity no growth of the kinetic energy), or unstable (it ran to its end
    past one of those limits)."""
    from jellywarp.run import run_scene
    from jellywarp.numerics import velocity_scale
    row = dict(case=path.stem, verdict="", cause="", steps=0, wall_time=0.0,
               max_residual=float("nan"), kinetic_energy_ratio=float("nan"),
               divergence_ratio=float("nan"))
    try:
        scene = load_scene(path)
    except SceneError as err:
        row.update(verdict="refused", cause=str(err))
        return row
    ratios, energy = [], []

    def watch(view, record):
        energy.append(record.kinetic_energy)
        if record.max_divergence_before > 0:
            ratios.append(record.max_divergence / record.max_divergence_before)

    t0 = time.perf_counter()
    summary, _ = run_scene(scene, None, device=device, progress=False, on_step=watch)
    row.update(steps=summary.steps, wall_time=time.perf_counter() - t0,
               max_residual=summary.max_solver_residual)
    speed = velocity_scale(scene)
    if scene.bell is not None:
        from jellywarp.swim import kinematics_of
        speed = max(speed, kinematics_of(scene.bell).max_normal_speed())
    box = scene.domain.size[0] * scene.domain.size[1]
    reference = 0.5 * scene.fluid.density * speed**2 * box
    if energy:
        # water that never moves is stable however small its velocity scale
        row["kinetic_energy_ratio"] = max(energy) / reference if reference > 0 else \
            0.0 if max(energy) == 0 else float("inf")
    if ratios:
        row["divergence_ratio"] = float(np.median(ratios))
    if summary.error:
        row.update(verdict="stopped", cause=summary.error)
        return row
    broken = []
    if not row["kinetic_energy_ratio"] <= LIMITS["kinetic_energy"]:
        broken.append(f"kinetic energy {row['kinetic_energy_ratio']:.3g} of the box's at the "
                      f"velocity scale {speed:.3g} m/s")
    if not row["divergence_ratio"] <= LIMITS["divergence_ratio"] and ratios:
        broken.append(f"median divergence ratio {row['divergence_ratio']:.3g}")
    if not row["max_residual"] <= LIMITS["residual"]:
        broken.append(f"solver residual {row['max_residual']:.3g}")
    if scene.fluid.viscosity == 0 and energy and max(energy) > energy[0] * (1 + 1e-9):
        broken.append(f"inviscid kinetic energy grew by {max(energy) / energy[0] - 1:.3g}")
    row.update(verdict="unstable" if broken else "stable", cause="; ".join(broken))
    return row


def stability_report(args) -> int:
    """`jellywarp report stability`: every case of the catalogue (scenes/stability/) one after
    another, its verdict against the expected one; a table (.txt, .csv) and a PNG."""
    from jellywarp.devices import check_device
    check_device(args.device)
    cases = stability_cases(args.scenes)
    rows = []
    print(f"stability: {len(cases)} cases from {args.scenes}, device {args.device}")
    for case in cases:
        row = judge(case["path"], args.device)
        row.update(expected=case["expected"], stresses=case["stresses"],
                   agrees=row["verdict"] == case["expected"])
        rows.append(row)
        print(f"  {row['case']:28} {row['verdict']:9} (expected {row['expected']:8}) "
              f"{row['steps']:>6} steps {row['wall_time']:>7.1f} s  {row['cause'][:90]}",
              flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    head = (f"{'case':28} {'verdict':9} {'expected':9} {'steps':>6} {'wall s':>7} "
            f"{'residual':>9} {'KE/KE_ref':>9} {'div ratio':>9}  cause")
    num = lambda v, f: "-" if not np.isfinite(v) else format(v, f)
    lines = [head] + [f"{r['case']:28} {r['verdict']:9} {r['expected']:9} {r['steps']:>6} "
                      f"{r['wall_time']:>7.1f} {num(r['max_residual'], '.2e'):>9} "
                      f"{num(r['kinetic_energy_ratio'], '.3g'):>9} "
                      f"{num(r['divergence_ratio'], '.3g'):>9}  {r['cause']}" for r in rows]
    agree = sum(r["agrees"] for r in rows)
    lines.append(f"{agree} of {len(rows)} cases gave the verdict they expect. Limits of a stable "
                 f"run: kinetic energy at most {LIMITS['kinetic_energy']:g} x that of the whole "
                 "box at the scene's velocity scale (KE/KE_ref), median divergence ratio after/"
                 f"before the projection at most {LIMITS['divergence_ratio']:g}, every solve's "
                 f"residual at most {LIMITS['residual']:g}, no particle inside a body, and "
                 "without viscosity no growth of the kinetic energy.")
    text = "\n".join(lines)
    print(text)
    (out / "stability.txt").write_text(text + "\n")
    with open(out / "stability.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    _plot_stability(rows, out / "stability.png")
    print(f"wrote {out / 'stability.txt'}, .csv and .png")
    return 0 if agree == len(rows) else 1


def _plot_stability(rows: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colours = dict(stable="C2", stopped="C1", refused="0.6", unstable="C3")
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 0.32 * len(rows) + 1.6), dpi=110,
                             sharey=True)
    y = np.arange(len(rows))
    for ax, key, label in ((axes[0], "kinetic_energy_ratio", "kinetic energy / KE_ref"),
                           (axes[1], "max_residual", "worst solver residual")):
        values = np.array([r[key] for r in rows], dtype=float)
        shown = np.where(np.isfinite(values) & (values > 0), values, np.nan)
        ax.barh(y, shown, color=[colours[r["verdict"]] for r in rows])
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3, axis="x")
    axes[0].axvline(LIMITS["kinetic_energy"], color="k", linestyle=":")
    axes[1].axvline(LIMITS["residual"], color="k", linestyle=":")
    axes[0].set_yticks(y, [f"{r['case']} ({r['verdict']}"
                           + ("" if r["agrees"] else f", expected {r['expected']}") + ")"
                           for r in rows], fontsize=7)
    axes[0].invert_yaxis()
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
    axes[1].legend(handles, list(colours), fontsize=7, loc="lower right")
    fig.suptitle("stability catalogue (dotted: the limits of a stable run)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
