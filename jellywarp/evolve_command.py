"""`jellywarp evolve SCENE ...` and `jellywarp evolve --resume DIR`: an evolution (jellywarp.evolve)
set up from the command line, run, and its results printed and drawn.

Outputs in DIR: ``evolve.h5`` (every creature evaluated, the generations, the settings),
``best.toml`` (the best creature as a complete scene for `jellywarp run`), ``fitness.png``,
``contours.png``, ``genes.png``, and ``checkpoint.pkl``, which ``--resume DIR`` continues from.
"""

import sys
from pathlib import Path

from jellywarp.cluster import RayEvaluator
from jellywarp.devices import check_device
from jellywarp.evaluation import EvolutionError
from jellywarp.evolve import Evolution
from jellywarp.evolve_store import CHECKPOINT, EVOLVE_H5, stored_device
from jellywarp.genome import Genome
from jellywarp.plots import plot_evolution
from jellywarp.scene import Evolve, SceneError, load_scene, with_values


def evolve_command(args) -> int:
    """`jellywarp evolve SCENE ...` and `jellywarp evolve --resume DIR`."""
    if args.resume is not None:
        given = [name for name, value in (("SCENE", args.scene), ("--optimizer", args.optimizer),
                                          ("--population", args.population),
                                          ("--cycles", args.cycles),
                                          ("--set", args.overrides or None),
                                          ("--seed", args.seed)) if value is not None]
        if given:
            raise SceneError(f"evolve --resume continues the evolution as it was set up: "
                             f"{', '.join(given)} cannot change it (only --generations, "
                             "--device and --cluster can be given)")
        run = Evolution.resume(args.resume, None, not args.quiet, args.device)
        check_device(run.device)
        run.evaluator = _evaluator(args, run.device) or run.evaluator
        if args.device and args.device != stored_device(args.resume):
            print(f"evolve: note: resuming on {args.device}, not on "
                  f"{stored_device(args.resume)}: the results will differ in their last bits "
                  "from a run that never stopped")
        print(f"evolve: resuming {args.resume} after generation {run.generation} "
              f"({len(run.records)} creatures evaluated)")
    else:
        if args.scene is None:
            raise SceneError("evolve: give a SCENE, or --resume DIR")
        overrides = list(args.overrides)
        for key, value in (("optimizer", args.optimizer), ("population", args.population),
                           ("generations", args.generations), ("cycles", args.cycles)):
            if value is not None:
                overrides.append(f"evolve.{key}={value!r}" if isinstance(value, str)
                                 else f"evolve.{key}={value}")
        scene = load_scene(args.scene, overrides)
        if scene.bell is None:
            raise SceneError(f"{args.scene}: evolution needs a scene with a [bell]")
        if scene.evolve is None:
            scene = with_values(scene, {"evolve.optimizer": Evolve().optimizer})
        Genome(scene)   # a genome with nothing free is refused here
        out = Path(args.out) if args.out else Path("runs") / f"evolve_{scene.name}"
        if (out / CHECKPOINT).exists():
            raise SceneError(f"{out} holds an evolution already: --resume {out} continues it, "
                             "or choose another --out")
        device = args.device or "cpu"
        check_device(device)
        evaluator = _evaluator(args, device)
        seed = 0 if args.seed is None else args.seed
        run = Evolution(scene, out, device, seed, evaluator, not args.quiet)
        e = run.settings
        print(f"evolve: {scene.name}, {e.optimizer}, population {e.population}, up to "
              f"{e.generations} generations of {e.cycles} cycle(s) each, {len(run.genome)} "
              f"genes ({', '.join(run.genome.names)}), fitness normalised: "
              f"{scene.fitness.normalise}, device {device}, seed {seed}, out {out}")
    try:
        result = run.run(args.generations if args.resume is not None else None)
    except EvolutionError as err:
        print(f"jellywarp: error: {err}", file=sys.stderr)
        return 1
    finally:
        run.evaluator.close()
    best = result["best"]
    initial = result["initial"]
    print(f"evolve: {result['generations']} generation(s), {result['evaluations']} creatures, "
          f"{'converged' if result['converged'] else 'not converged'} within "
          f"{100 * run.settings.tolerance:g}%, {result['wall_time']:.1f} s")
    if initial is not None:
        print(f"initial creature: fitness {initial.fitness:.5g} (raw {initial.raw_fitness:.5g}: "
              f"D {initial.distance:.4g} m, E^b {initial.bending_energy:.4g}, E^l "
              f"{initial.energy_loss:.4g} J/m)")
    if best is not None:
        genes = ", ".join(f"{n} {v:.5g}" for n, v in zip(run.genome.names,
                                                         run.genome.values(best.genome)))
        print(f"best creature: generation {best.generation}, fitness {best.fitness:.5g} (raw "
              f"{best.raw_fitness:.5g}: D {best.distance:.4g} m, E^b {best.bending_energy:.4g}, "
              f"E^l {best.energy_loss:.4g} J/m); {genes}")
        print(f"wrote {run.write_best()}")
    for path in plot_evolution(run.out / EVOLVE_H5, run.out):
        print(f"wrote {path}")
    print(f"wrote {run.out / EVOLVE_H5} and {run.out / CHECKPOINT}")
    return 0


def _evaluator(args, device):
    """A Ray cluster's evaluator with --cluster; None (the local one) without."""
    if getattr(args, "cluster", None):
        return RayEvaluator(args.cluster, device or "cpu")
    return None
