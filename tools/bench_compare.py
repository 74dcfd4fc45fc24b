"""Speed and Warp compile time before and after a refactor, interleaved runs of two commits.

    .venv/bin/python tools/bench_compare.py [--old fe2d1bf] [--new HEAD|worktree] [--runs 5]
        [--steps 20|cycle] [--config SCENE:SIZES:BATCHES ...] [--only speed|compile]

Each commit is exported with ``git archive`` (``--new worktree``: /work/main's working tree as
it is) and run from its folder with PYTHONPATH pointing at it, as tools/same_answers.py does.

Speed: for each configuration (default scenes/aurelia.toml at 100 x 100 and
scenes/aurelia_small.toml at 50 x 50, each with B = 1 and 16 creatures) one process per commit
and run, interleaved: run 1 old, run 1 new, run 2 old, run 2 new, ... The number is the
benchmark's "total" column: wall milliseconds per batch step after 3 warm-up steps.
  * ``--steps cycle``: ``python -m jellywarp benchmark --scene S --sizes N --batch 1,16``
    itself, its printed table parsed; a bell scene is timed over one whole cycle (80 steps for
    aurelia at 100 x 100: about 2.5 min a run at B = 16 on one core; about 35 min in all for
    --runs 5, compile time included).
  * ``--steps N`` (default 20): the same loop as the benchmark (jellywarp.reports.benchmark:
    the scene at N x N, stroke_variants for B creatures, Batch(profile=True) inside Warp's
    memory tracker, 3 warm-up steps, then the timed steps) over the first N steps of the cycle
    instead of all of them; run by a small driver with the commit's own modules. About 15 min in
    all for --runs 5 on an idle machine, compile time included (a B = 16 set-up at 100 x 100
    alone takes 10-20 s, not timed).
Printed: every sample, then per configuration the median old and new and the ratio new/old;
target: within --tolerance (5 %) of before.

Compile time: ``python -m jellywarp run scenes/aurelia_small.toml --set time.end=0.05`` (two steps)
with WARP_CACHE_PATH an empty new folder (cold: every module compiled), then again with that
cache (warm); compile time = cold - warm. Per commit: the modules and files the cache holds.
Interleaved too, --compile-runs times (default 3); target: the median new at most
--compile-limit (1.2) times the old.

One BLAS/OpenMP thread for every run (unless set already). The load average is printed with each
sample: with other work on the machine the samples spread; compare only numbers of one call.
Exit 1 when a target is missed.
"""

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from same_answers import REPO, last_line, make_tree  # noqa: E402

DEFAULT_CONFIGS = ("scenes/aurelia.toml:100:1,16", "scenes/aurelia_small.toml:50:1,16")

# the benchmark's loop (jellywarp.reports.benchmark) over a given number of steps
DRIVER = r"""
import json, sys, time
import warp as wp
try:
    from jellywarp.devices import check_device
except ImportError:
    from jellywarp.cli import check_device
from jellywarp.batch import Batch
from jellywarp.reports import stroke_variants
from jellywarp.run import creature_of
from jellywarp.scene import load_scene

scene_path, sizes, batches, steps, device = sys.argv[1], sys.argv[2], sys.argv[3], \
    int(sys.argv[4]), sys.argv[5]
check_device(device)
dev = wp.get_device(device)
bell = load_scene(scene_path).bell is not None
for n in [int(s) for s in sizes.split(",")]:
    base = load_scene(scene_path, [f"domain.resolution=[{n},{n}]", "time.end=1e6"])
    for count in [int(s) for s in batches.split(",")]:
        scenes = stroke_variants(base, count) if bell else [base] * count
        t0 = time.perf_counter()
        creatures = [creature_of(s) for s in scenes]
        with wp.ScopedMemoryTracker("benchmark", print=False,
                                    report_func=lambda *a: None) as tracker:
            tracker.clear()
            batch = Batch(base, creatures, device, profile=True)
            setup = time.perf_counter() - t0
            for _ in range(3):
                batch.step()
            t1 = time.perf_counter()
            for _ in range(steps):
                batch.step()
            wp.synchronize_device(dev)
            wall = time.perf_counter() - t1
        print("ROW " + json.dumps(dict(grid=f"{n}x{n}", B=count, steps=steps,
                                       total_ms=1e3 * wall / steps, setup_s=setup)), flush=True)
"""


def parse_config(text: str):
    try:
        scene, sizes, batches = text.rsplit(":", 2)
        [int(s) for s in sizes.split(",")], [int(b) for b in batches.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--config {text}: expected SCENE:SIZES:BATCHES, e.g. "
                                         "scenes/aurelia.toml:100:1,16") from None
    return scene, sizes, batches


def parse_table(text: str) -> list:
    """The rows of `jellywarp benchmark`'s printed table: dicts grid, B, steps, total_ms."""
    header, rows = None, []
    for line in text.splitlines():
        tokens = line.split()
        if tokens[:3] == ["grid", "B", "steps"] and "total" in tokens:
            header = tokens
            continue
        if header and tokens and re.fullmatch(r"\d+x\d+", tokens[0]):
            k = header.index("total")
            setup = float(tokens[-1]) if header[-2:] == ["setup", "s"] else float("nan")
            rows.append(dict(grid=tokens[0], B=int(tokens[1]), steps=int(tokens[2]),
                             total_ms=float(tokens[k]), setup_s=setup))
    return rows


def load() -> str:
    try:
        return "load %.2f" % os.getloadavg()[0]
    except OSError:
        return "load ?"


def run(cmd, tree, env=None, timeout=None):
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=tree.root, env=env or tree.env(), capture_output=True,
                       text=True, timeout=timeout)
    return p, time.perf_counter() - t0


def speed_sample(tree, config, args, python, work):
    scene, sizes, batches = config
    if args.steps == "cycle":
        cmd = [python, "-m", "jellywarp", "benchmark", "--scene", scene, "--sizes", sizes,
               "--batch", batches, "--device", "cpu"]
        p, wall = run(cmd, tree, timeout=args.timeout)
        rows = parse_table(p.stdout)
    else:
        driver = work / "bench_driver.py"
        if not driver.exists():
            driver.write_text(DRIVER)
        cmd = [python, str(driver), scene, sizes, batches, str(args.steps), "cpu"]
        p, wall = run(cmd, tree, timeout=args.timeout)
        rows = [json.loads(line[4:]) for line in p.stdout.splitlines() if line.startswith("ROW ")]
    if p.returncode != 0 or not rows:
        hint = "" if args.steps == "cycle" else (" (the driver uses jellywarp.batch.Batch, "
                                                 "reports.stroke_variants, run.creature_of: "
                                                 "try --steps cycle)")
        raise SystemExit(f"{tree.label}: {' '.join(cmd)} failed (exit {p.returncode}): "
                         f"{last_line(p.stderr) or last_line(p.stdout)}{hint}")
    return rows, wall


def cache_contents(cache: Path) -> tuple[int, int]:
    """(modules, files) in a Warp kernel cache folder."""
    modules = files = 0
    for dirpath, dirnames, filenames in os.walk(cache):
        modules += sum(1 for d in dirnames if d.startswith("wp_"))
        files += len(filenames)
    return modules, files


def compile_sample(tree, args, python, work, k):
    cache = Path(tempfile.mkdtemp(prefix=f"cache-{tree.label}-{k}-", dir=work))
    env = tree.env()
    env["WARP_CACHE_PATH"] = str(cache)
    out = work / f"compile-{tree.label}-{k}"
    cmd = [python, "-m", "jellywarp", "run", args.compile_scene, "--out", str(out), "--quiet",
           "--set", f"time.end={args.compile_end}"]
    times = []
    for attempt in ("cold", "warm"):
        p, wall = run(cmd, tree, env=env, timeout=args.timeout)
        if p.returncode != 0:
            raise SystemExit(f"{tree.label}: {' '.join(cmd)} ({attempt}) failed (exit "
                             f"{p.returncode}): {last_line(p.stderr) or last_line(p.stdout)}")
        times.append(wall)
        if attempt == "cold":
            modules, files = cache_contents(cache)
            names = sorted(d for _, ds, _ in os.walk(cache) for d in ds if d.startswith("wp_"))
    shutil.rmtree(cache, ignore_errors=True)
    shutil.rmtree(out, ignore_errors=True)
    return dict(cold=times[0], warm=times[1], compile=times[0] - times[1], modules=modules,
                files=files, names=names)


def median(values):
    return statistics.median(values) if values else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    ap.add_argument("--old", default="fe2d1bf", help="the reference commit (default fe2d1bf)")
    ap.add_argument("--new", default="HEAD", help="commit to time, or 'worktree' (default HEAD)")
    ap.add_argument("--runs", type=int, default=5, help="interleaved runs per commit (default 5)")
    ap.add_argument("--steps", default="20", help="timed steps per configuration after the 3 "
                    "warm-up steps (default 20), or 'cycle': the benchmark command itself, one "
                    "whole cycle of a bell")
    ap.add_argument("--config", dest="configs", action="append", type=parse_config, default=None,
                    metavar="SCENE:SIZES:BATCHES", help="a configuration, e.g. "
                    "scenes/aurelia.toml:100:1,16 (repeatable; default "
                    + " and ".join(DEFAULT_CONFIGS) + ")")
    ap.add_argument("--only", choices=("speed", "compile"), default=None,
                    help="measure only the speed or only the compile time")
    ap.add_argument("--compile-runs", type=int, default=3, help="interleaved cold/warm pairs per "
                    "commit (default 3)")
    ap.add_argument("--compile-scene", default="scenes/aurelia_small.toml")
    ap.add_argument("--compile-end", default="0.05", help="time.end of the compile run "
                    "(default 0.05 s: two steps of aurelia_small)")
    ap.add_argument("--tolerance", type=float, default=0.05, help="speed target: new within "
                    "this fraction of old (default 0.05)")
    ap.add_argument("--compile-limit", type=float, default=1.2, help="compile target: new at "
                    "most this many times old (default 1.2)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per process")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="keep the exported trees in DIR (default: a temporary folder)")
    ap.add_argument("--python", default=None, help="interpreter (default REPO/.venv/bin/python)")
    args = ap.parse_args(argv)
    if args.steps != "cycle":
        try:
            if int(args.steps) < 1:
                raise ValueError
        except ValueError:
            ap.error(f"--steps {args.steps}: a positive number or 'cycle'")
    args.configs = args.configs or [parse_config(c) for c in DEFAULT_CONFIGS]
    python = args.python or (str(REPO / ".venv/bin/python")
                             if (REPO / ".venv/bin/python").exists() else sys.executable)
    if args.keep:
        work = args.keep.resolve()
        work.mkdir(parents=True, exist_ok=True)
        if any(work.iterdir()):
            raise SystemExit(f"--keep {work}: the folder is not empty")
    else:
        work = Path(tempfile.mkdtemp(prefix="jw-bench-compare-"))
    t0 = time.perf_counter()
    try:
        return _main(args, python, work)
    except KeyboardInterrupt:
        print("interrupted")
        return 130
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        print(f"({(time.perf_counter() - t0) / 60:.1f} min)")


def _main(args, python, work) -> int:
    old = make_tree("old", args.old, work / "trees", python)
    new = make_tree("new", args.new, work / "trees", python)
    trees = (old, new)
    print(f"old: {args.old} = {old.describe}")
    print(f"new: {args.new} = {new.describe}")
    env = old.env()
    print(f"{os.cpu_count()} CPU(s), {load()}; threads OMP/OPENBLAS/MKL "
          f"{env['OMP_NUM_THREADS']}/{env['OPENBLAS_NUM_THREADS']}/{env['MKL_NUM_THREADS']}; "
          f"device cpu")
    missed = []

    if args.only != "compile":
        if args.steps == "cycle":
            what = ("`jellywarp benchmark` itself: ms per batch step over one whole cycle (a bell "
                    "scene) or 50 steps (a fluid one) after 3 warm-up steps")
        else:
            what = (f"the benchmark's loop over {args.steps} steps after 3 warm-up steps (the "
                    "benchmark itself times a bell's whole cycle: --steps cycle)")
        print(f"\nspeed: {what}; {args.runs} interleaved runs per commit")
        samples = {}   # (scene, grid, B) -> {"old": [ms], "new": [ms], "setup": {...}}
        for k in range(args.runs):
            for config in args.configs:
                for tree in trees:
                    rows, wall = speed_sample(tree, config, args, python, work)
                    for r in rows:
                        key = (config[0], r["grid"], r["B"])
                        s = samples.setdefault(key, {"old": [], "new": [], "setup_old": [],
                                                     "setup_new": [], "steps": r["steps"]})
                        s[tree.label].append(r["total_ms"])
                        s[f"setup_{tree.label}"].append(r["setup_s"])
                    print(f"  run {k + 1}/{args.runs} {tree.label:3} {Path(config[0]).name:20} "
                          + ", ".join(f"{r['grid']} B={r['B']}: {r['total_ms']:.2f} ms"
                                      for r in rows)
                          + f"  ({wall:.0f} s, {load()})", flush=True)
        print(f"\n{'scene':20} {'grid':>8} {'B':>3} {'steps':>5} {'old ms':>9} {'new ms':>9} "
              f"{'new/old':>7} {'min n/o':>7}  {'setup s old/new':>15}  samples old | new [ms]")
        for (scene, grid, count), s in samples.items():
            mo, mn = median(s["old"]), median(s["new"])
            ratio = mn / mo
            verdict = ("ok" if ratio <= 1 + args.tolerance else
                       f"SLOWER by {100 * (ratio - 1):.1f}%")
            if ratio < 1 - args.tolerance:
                verdict = f"ok (faster by {100 * (1 - ratio):.1f}%)"
            if ratio > 1 + args.tolerance:
                missed.append(f"{Path(scene).name} {grid} B={count}")
            print(f"{Path(scene).name:20} {grid:>8} {count:>3} {s['steps']:>5} {mo:>9.2f} "
                  f"{mn:>9.2f} {ratio:>7.3f} {min(s['new']) / min(s['old']):>7.3f}  "
                  f"{median(s['setup_old']):>7.2f}/"
                  f"{median(s['setup_new']):<7.2f}  "
                  + " ".join(f"{v:.1f}" for v in s["old"]) + " | "
                  + " ".join(f"{v:.1f}" for v in s["new"]) + f"  {verdict}")
        print(f"target: the median new within {100 * args.tolerance:g}% of the old "
              f"(ratio new/old of the medians at most {1 + args.tolerance:g}); 'min n/o': the "
              "ratio of the fastest samples, the least disturbed by other work (for information)")

    if args.only != "speed":
        print(f"\ncompile: `jellywarp run {args.compile_scene} --set time.end="
              f"{args.compile_end}` with an empty WARP_CACHE_PATH (cold), then again (warm); "
              f"compile = cold - warm; {args.compile_runs} interleaved pair(s) per commit")
        found = {"old": [], "new": []}
        for k in range(args.compile_runs):
            for tree in trees:
                r = compile_sample(tree, args, python, work, k)
                found[tree.label].append(r)
                print(f"  run {k + 1}/{args.compile_runs} {tree.label:3} cold {r['cold']:6.1f} s "
                      f"warm {r['warm']:5.1f} s compile {r['compile']:6.1f} s; "
                      f"{r['modules']} modules, {r['files']} files in the cache ({load()})",
                      flush=True)
        co, cn = (median([r["compile"] for r in found[s]]) for s in ("old", "new"))
        for side in ("old", "new"):
            print(f"  {side} modules: {' '.join(found[side][0]['names'])}")
        ratio = cn / co if co > 0 else float("nan")
        verdict = "ok" if ratio <= args.compile_limit else "OVER the limit"
        if not ratio <= args.compile_limit:
            missed.append("compile time")
        mods = {s: found[s][0]["modules"] for s in found}
        files = {s: found[s][0]["files"] for s in found}
        print(f"compile time median: old {co:.1f} s, new {cn:.1f} s, new/old {ratio:.3f} "
              f"(target at most {args.compile_limit:g}: {verdict}); modules old {mods['old']} "
              f"new {mods['new']}, files old {files['old']} new {files['new']}")

    print("\n" + ("targets missed: " + ", ".join(missed) if missed else "all targets met"))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
