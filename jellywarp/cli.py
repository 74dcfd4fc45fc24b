"""The command line, ``jellywarp COMMAND ...`` (or ``python -m jellywarp``): every command's
parser and help texts (DESCRIPTION, EXIT_STATUS; tests/test_cli.py checks that every option
has a help text) and what each command runs."""

import argparse
import sys
from pathlib import Path

import h5py

from jellywarp.devices import check_device
from jellywarp.evolve_command import evolve_command
from jellywarp.evolve_store import EVOLVE_H5, evolution_file, store_run_fitness
from jellywarp.plots import plot_frame, plot_swim, swim_png_paths
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene
from jellywarp.solvers import CHOICES, SolverUnavailable
from jellywarp.sweep import run_sweep
from jellywarp.validation import ModeAmplitude, measure

DESCRIPTION = """\
jellywarp simulates a swimming jellyfish: a 2D bell in water, by the meshless method of the
paper, on NVIDIA Warp (CPU or CUDA). A scene file (TOML; examples in scenes/) sets up the
water, the bell and the run. The commands run scenes, sweep and evolve a bell's stroke, report
convergence, stability and speed, and plot, render and export what a run wrote. It also runs as
python -m jellywarp. Each command has its own help: jellywarp COMMAND --help."""

EXIT_STATUS = """\
exit status:
  0  done
  1  the work ran and failed: a simulation stopped on a check (NaN, CFL past its limit; the
     run.h5 written so far stays readable), an evolution could not go on, a case of the
     stability report gave another verdict than the one it expects, or a known answer of
     the coupling report missed its tolerance (an unexpected error prints a traceback and
     exits 1 too)
  2  bad arguments, a bad scene or --set, a missing input file, a refused --resume, or a CUDA
     device this machine lacks
  3  a missing dependency (a Python package, e.g. ray for --cluster) or a solver backend that
     cannot run here (./setup.sh installs them)"""

KEYS = ("every key, its default and its meaning: the table in README.md, section \"Scenes\" "
        "(made by jellywarp.scene.describe_keys())")


def _device(name: str) -> str:
    if name != "cpu" and not name.startswith("cuda"):
        raise argparse.ArgumentTypeError(f"--device {name}: expected cpu or cuda[:N]")
    return name


def _scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--device", type=_device, default="cpu", help="cpu or cuda:0 (default cpu)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key (repeatable), e.g. --set domain.resolution=[64,64]"
                        f"; {KEYS}")


def _command(sub, name: str, text: str) -> argparse.ArgumentParser:
    """A command's parser: ``text`` in the list of commands and atop its own --help."""
    return sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (what `jellywarp --help` and `jellywarp COMMAND --help`
    print)."""
    ap = argparse.ArgumentParser(prog="jellywarp", description=DESCRIPTION, epilog=EXIT_STATUS,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                            title="commands")

    run = _command(sub, "run", "run a scene and write its run.h5 (into --out)")
    _scene_args(run)
    run.add_argument("--out", type=Path, default=None,
                     help="output folder (default runs/NAME, NAME the scene's name)")
    run.add_argument("--seed", type=int, default=0, help="random seed (stored in the output)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--resume", type=Path, default=None, metavar="DIR",
                     help="go on with the run in DIR (killed, or finished and given a later "
                          "time.end) from its last frame, as if it had never stopped")
    run.add_argument("--evolution", type=Path, default=None, metavar="EVOLVE.h5",
                     help="an evolution's evolve.h5 (or its folder): when SCENE is one of its "
                          "creatures, also store in run.h5 the normalised fitness that "
                          "evolution ranks by (attribute fitness_normalised, its definition "
                          "in /normalisation); default: the evolve.h5 beside SCENE, as for "
                          "DIR/best.toml")

    sweep = _command(sub, "sweep", "run the cartesian product of values of per-creature keys "
                     "as one batch: a run.h5 each, a summary table and a plot")
    _scene_args(sweep)
    sweep.add_argument("axes", nargs="+", metavar="KEY=V1,V2,...",
                       help="a key of the creatures ([bell], [fitness], time.end, ...) and its "
                            "values, e.g. bell.t_cont=0.3,0.39,0.5")
    sweep.add_argument("--out", type=Path, default=None, help="folder (default runs/sweep_NAME)")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")

    evolve = _command(sub, "evolve", "evolve a bell's stroke (the paper's genetic algorithm or "
                      "CMA-ES) to maximise eq. 13")
    evolve.add_argument("scene", nargs="?", default=None, help="scene file (TOML) with a [bell] "
                        "(and its [evolve] settings); not needed with --resume")
    evolve.add_argument("--optimizer", choices=("ga", "cmaes"), default=None,
                        help="ga (default) or cmaes; sets evolve.optimizer")
    evolve.add_argument("--population", type=int, default=None,
                        help="creatures per generation (default evolve.population)")
    evolve.add_argument("--generations", type=int, default=None,
                        help="most generations of children (default evolve.generations)")
    evolve.add_argument("--cycles", type=int, default=None,
                        help="cycles each creature swims (default evolve.cycles)")
    evolve.add_argument("--device", type=_device, default=None, help="cpu or cuda:0 (default cpu)")
    evolve.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    evolve.add_argument("--out", type=Path, default=None, help="folder (default runs/evolve_NAME)")
    evolve.add_argument("--resume", type=Path, default=None, metavar="DIR",
                        help="continue the evolution in DIR from its last generation")
    evolve.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="spread each generation over a Ray cluster (local:N starts one of "
                             "N workers here)")
    evolve.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help=f"override a scene key (repeatable); {KEYS}")
    evolve.add_argument("--quiet", action="store_true", help="no progress")

    report = _command(sub, "report", "reports that run a scene many times, or compare "
                      "evolutions")
    rsub = report.add_subparsers(dest="report", required=True, metavar="REPORT",
                                 title="reports")
    conv = _command(rsub, "convergence", "error against wall time at several resolutions, for "
                    "each remap and lambda; for a [bell] scene, the distance swum")
    _scene_args(conv)
    conv.add_argument("--resolutions", default=None,
                      help="comma-separated node counts along the longer side (default "
                           "32,64,100; 32,50,70,100 for a bell)")
    conv.add_argument("--settings", default=None,
                      help="'all' or comma-separated remap/lambda pairs, e.g. mls2/lattice "
                           "(default all; for a bell the scene's own and shepard/continuum)")
    conv.add_argument("--cycles", type=int, default=None,
                      help="a bell: the distance in the last of this many cycles from rest "
                           "(default 1)")
    conv.add_argument("--out", type=Path, default=Path("runs/convergence"),
                      help="folder (default runs/convergence)")
    coup = _command(rsub, "coupling", "the near-body coupling against known answers (added "
                    "mass, momentum, divergence, Archimedes, the oscillating and the towed "
                    "cylinder), each at several grids: error, order, verdict")
    coup.add_argument("--cases", default="all",
                      help="'all' (the default) or comma-separated cases of the study, e.g. "
                           "added_mass,coasting_penalized (an unknown name lists them all)")
    coup.add_argument("--quick", action="store_true",
                      help="the coarse grids only (seconds to a minute a case)")
    coup.add_argument("--device", type=_device, default="cpu", help="cpu or cuda:0 (default cpu)")
    coup.add_argument("--set", dest="overrides", action="append", default=[],
                      metavar="KEY=VALUE", help="a scene key every case runs with (repeatable, "
                      f"after the case's own), e.g. --set method.inactive_band=0.15; {KEYS}")
    coup.add_argument("--out", type=Path, default=Path("runs/coupling"),
                      help="folder (default runs/coupling)")
    evo = _command(rsub, "evolution", "evolutions (evolve.h5) against each other: best fitness "
                   "against creatures evaluated")
    evo.add_argument("dirs", nargs="+", type=Path, help="folders searched for evolve.h5")
    evo.add_argument("--out", type=Path, default=None, help="folder (default the first DIR)")
    stab = _command(rsub, "stability", "the catalogue of stiff and extreme cases, each with its "
                    "verdict: stable, stopped or refused")
    stab.add_argument("--device", type=_device, default="cpu", help="cpu or cuda:0 (default cpu)")
    stab.add_argument("--scenes", type=Path, default=Path("scenes/stability"),
                      help="the catalogue's folder (default scenes/stability)")
    stab.add_argument("--out", type=Path, default=Path("runs/stability"),
                      help="folder (default runs/stability)")
    subs = _command(rsub, "substeps", "the paper's Table 1: time steps per cycle against wall "
                    "time and distance swum, for a [bell] scene")
    _scene_args(subs)
    subs.add_argument("--steps", default="6,10,14,18,20,40",
                      help="time steps per cycle to try (default 6,10,14,18,20,40)")
    subs.add_argument("--cycles", type=int, default=1, help="cycles per run (default 1)")
    subs.add_argument("--out", type=Path, default=Path("runs/substeps"),
                      help="folder (default runs/substeps)")

    plot = _command(sub, "plot", "PNGs of run.h5: a frame's speed, streamlines and pressure; "
                    "for a bell, its velocity over each cycle and the vorticity")
    plot.add_argument("run", type=Path, help="run.h5")
    plot.add_argument("--frame", type=int, default=-1, help="frame index (default: the last)")
    plot.add_argument("--out", type=Path, default=None, metavar="X.png",
                      help="the frame's PNG; a bell run's two others go beside it as "
                           "X_bell_velocity.png and X_vorticity.png (default: last_frame.png, "
                           "or frameK.png with --frame K, bell_velocity.png and vorticity.png "
                           "beside the run)")

    render = _command(sub, "render", "ray-trace a bell run's frames to PNGs and a video")
    render.add_argument("run", type=Path, help="run.h5 of a scene with [bell]")
    render.add_argument("--out", type=Path, default=None,
                        help="folder (default render/ beside the run)")
    render.add_argument("--width", type=int, default=None,
                        help="image width in pixels (default render.width)")
    render.add_argument("--height", type=int, default=None,
                        help="image height in pixels (default render.height)")
    render.add_argument("--spp", type=int, default=None,
                        help="samples per pixel (default render.spp)")
    render.add_argument("--frames", default=None, metavar="A:B",
                        help="frame indices, a Python slice, e.g. 0:40 (default all)")
    render.add_argument("--device", type=_device, default="cpu",
                        help="cpu or cuda:0 for the ray tracer (default cpu)")
    render.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="render.KEY=VALUE", help="override a [render] key (repeatable), "
                        f"e.g. --set render.veins=8; {KEYS}")
    render.add_argument("--quiet", action="store_true", help="no progress bar")

    export = _command(sub, "export", "ParaView files of a run: the revolved bell and the water "
                      "particles per frame, and a .pvd series")
    export.add_argument("run", type=Path, help="run.h5")
    export.add_argument("--vtk", type=Path, required=True, metavar="DIR", help="output folder")
    export.add_argument("--frames", default=None, metavar="A:B",
                        help="frame indices, a Python slice, e.g. 0:40 (default all)")

    bench = _command(sub, "benchmark", "time per step of a batch of creatures by phase; "
                     "creature-cycles and particle-steps per second")
    bench.add_argument("--scene", default="scenes/cavity.toml",
                       help="scene to time (default scenes/cavity.toml, from the repository root)")
    bench.add_argument("--device", type=_device, default="cpu", help="cpu or cuda:0 (default cpu)")
    bench.add_argument("--sizes", default="50,100,200",
                       help="grid sizes to time, comma-separated: N times an N x N grid "
                            "(default 50,100,200)")
    bench.add_argument("--steps", type=int, default=50, help="steps timed in a fluid scene (a "
                       "bell scene times one cycle)")
    bench.add_argument("--batch", default="1", help="creatures per batch, e.g. 1,4,16 (their "
                       "strokes differ)")
    bench.add_argument("--solver", default=None, choices=CHOICES,
                       help="pressure solver (default: the scene's solver.name, auto unless set)")
    bench.add_argument("--graph", action="store_true", help="also time the step without a sync "
                       "per phase, as launched and as CUDA graphs (a CUDA device)")
    bench.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="a scene key (repeatable), e.g. --set "
                       f"method.pressure_rows=sbp; {KEYS}")
    bench.add_argument("--csv", type=Path, default=None, help="also write the table as CSV")
    bench.add_argument("--render", type=Path, default=None, metavar="RUN.h5",
                       help="time the renderer on a frame of this bell run instead")
    bench.add_argument("--resolution", default="1280x720", help="render benchmark image size")
    bench.add_argument("--spp", default="1,16", help="render benchmark samples per pixel")
    return ap


def main(argv=None) -> int:
    """Run the command of ``argv`` (default sys.argv); returns its exit status (EXIT_STATUS)."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "sweep":
            return run_sweep(args)
        if args.command == "evolve":
            return evolve_command(args)
        if args.command in ("report", "benchmark"):
            # imported here, not at the top: the reports package brings the renderer (for its
            # render benchmark), which a simulation never imports (tests/test_render.py)
            from jellywarp import reports
            if args.command == "report":
                return {"substeps": reports.substeps_report,
                        "convergence": reports.convergence_report,
                        "coupling": reports.coupling_report,
                        "evolution": reports.evolution_report,
                        "stability": reports.stability_report}[args.report](args)
            if args.render is not None:
                return reports.render_benchmark(args)
            return reports.benchmark(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "render":
            return _render(args)
        if args.command == "export":
            return _export(args)
    except SceneError as err:
        print(f"jellywarp: error: {err}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as err:
        print(f"jellywarp: error: a dependency is missing ({err}); run ./setup.sh",
              file=sys.stderr)
        return 3
    except SolverUnavailable as err:
        print(f"jellywarp: error: {err}", file=sys.stderr)
        return 3
    return 0


def _run(args) -> int:
    scene = load_scene(args.scene, args.overrides)
    check_device(args.device)
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise SceneError("--resume DIR goes on writing in DIR: leave out --out")
    beside = Path(args.scene).parent / EVOLVE_H5
    evolution = args.evolution or (beside if beside.is_file() else None)
    if args.evolution is not None and scene.bell is None:
        raise SceneError(f"--evolution {args.evolution}: {args.scene} has no [bell] to score")
    if args.evolution is not None and not evolution_file(args.evolution).is_file():
        raise SceneError(f"--evolution {args.evolution}: no {evolution_file(args.evolution)}")
    out = args.resume or args.out or Path("runs") / scene.name
    tracking = scene.validation.reference == "taylor_green" and args.resume is None
    tracker = ModeAmplitude(scene) if tracking else None
    summary, sim = run_scene(scene, out, device=args.device, seed=args.seed,
                             progress=not args.quiet, on_step=tracker,
                             resume=args.resume is not None)
    for line in summary.lines():
        print(line)
    if scene.validation.reference == "taylor_green" and not tracking:
        print("decay rate not measured: it is fitted over every step, and a resumed run "
              "sees only those after its checkpoint")
    elif tracking and len(tracker.times) < tracker.MIN_STEPS:
        print(f"decay rate not measured: the run has {len(tracker.times)} step(s), the fit "
              f"needs {tracker.MIN_STEPS}")
    if not summary.error and scene.validation.reference != "none":
        found = measure(scene, sim, tracker)
        print(f"against the {scene.validation.reference} reference: "
              + ", ".join(f"{k} {v:.4g}" for k, v in found.items()))
    if evolution is not None and summary.swim and not summary.error:
        value, why = store_run_fitness(summary.path, scene, summary.swim, evolution)
        print(f"fitness normalised as {evolution} ranks its creatures: {value:.5g} (stored as "
              "fitness_normalised)" if why == "" else f"no normalised fitness stored: {why}")
    return 1 if summary.error else 0


def _plot(args) -> int:
    if not args.run.is_file():
        raise SceneError(f"{args.run}: no such file")
    if args.out is None:
        out = args.run.with_name(f"frame{args.frame}.png" if args.frame >= 0 else
                                 "last_frame.png")
        velocity, vorticity = out.with_name("bell_velocity.png"), out.with_name("vorticity.png")
    else:
        out = args.out if args.out.suffix else args.out.with_suffix(".png")
        velocity, vorticity = swim_png_paths(out)
    print(f"wrote {plot_frame(args.run, out, args.frame)}")
    with h5py.File(args.run, "r") as f:
        swim = "frames/bell" in f and "[bell]" in f.attrs["scene"]   # not a rigid [body]
    if swim:
        for path in plot_swim(args.run, velocity, vorticity, args.frame):
            print(f"wrote {path}")
    return 0


def _render(args) -> int:
    if not args.run.is_file():
        raise SceneError(f"{args.run}: no such file")
    check_device(args.device)
    # imported here, not at the top: a simulation never imports the renderer (its kernels and
    # mesh module; tests/test_render.py checks it)
    from jellywarp.render import render_run
    out = args.out or args.run.parent / "render"
    done = render_run(args.run, out, args.width, args.height, args.spp, args.frames,
                      device=args.device, progress=not args.quiet, overrides=args.overrides)
    print(f"wrote {len(done['frames'])} frames ({done['width']}x{done['height']}, "
          f"{done['seconds_per_frame']:.2f} s per frame) to {out} and {done['video']}")
    return 0


def _export(args) -> int:
    if not args.run.is_file():
        raise SceneError(f"{args.run}: no such file")
    # imported here, not at the top: it brings the renderer's mesh module, which a simulation
    # never imports (tests/test_render.py), and pyvista
    from jellywarp.export import export_vtk
    series = export_vtk(args.run, args.vtk, args.frames)
    print(f"wrote {series} (open it in ParaView)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
