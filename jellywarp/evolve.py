"""`jellywarp evolve`: a population of creatures evolved to maximise eq. 13 (paper sec. 5-7).

Each generation is evaluated through one function, ``evaluate``, as one batched run on the
chosen device (or spread over a Ray cluster's devices, jellywarp.cluster): every creature swims
``evolve.cycles`` cycles from rest. A creature whose genome leaves its bounds or whose stroke
folds the contour is infeasible before any simulation; one whose run stops on a check is
infeasible after it; both are recorded with the reason and rank last.

The fitness is eq. 13 with the scene's weights, its terms divided by the initial creature's
(``fitness.normalise = "initial"``, the default: in SI units the time-mean bending energy, about
0.19 for aurelia, outweighs a distance of a few millimetres by orders of magnitude) or in SI
units (``"none"``); the raw D, E^b and E^l are always recorded.

Outputs in DIR: ``evolve.h5`` (every creature evaluated, the generations, the settings),
``best.toml`` (the best creature as a complete scene for `jellywarp run`), ``fitness.png``,
``contours.png``, ``genes.png``, and ``checkpoint.pkl``, the optimizer's whole state after the
last generation, which ``--resume DIR`` continues from (a run killed after its first generation
and resumed ends as one never stopped; the same seed on the same device gives the same
evolution).
"""

import json
import math
import os
import pickle
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np

import jellywarp
from jellywarp.genome import Genome
from jellywarp.optimize import OPTIMIZERS, converged
from jellywarp.scene import Evolve, Scene, SceneError, check_scene, scene_to_toml

CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_VERSION = 1


class EvolutionError(RuntimeError):
    """Evolution cannot go on (the initial creature cannot normalise the fitness, ...)."""


@dataclass
class Evaluation:
    """One creature evaluated: its generation and scaled genes, whether it was feasible (and
    why not), its raw eq. 13 terms (D [m], E^b, E^l [J/m]) and raw fitness, the fitness the
    optimizer saw (-inf when infeasible), its stroke, and its share of the batch's wall time."""

    generation: int
    genome: np.ndarray
    feasible: bool
    reason: str = ""
    distance: float = float("nan")
    bending_energy: float = float("nan")
    energy_loss: float = float("nan")
    raw_fitness: float = float("nan")
    fitness: float = -math.inf
    stroke: dict = field(default_factory=dict)
    wall_time: float = 0.0


class LocalEvaluator:
    """Runs a list of creatures' scenes as one batch on ``device``."""

    def __init__(self, device: str, progress: bool):
        self.device, self.progress = device, progress

    def run(self, scenes: list, label: str) -> list[dict]:
        from jellywarp.run import run_batch
        summaries, _ = run_batch(scenes, device=self.device, progress=self.progress,
                                 label=label)
        return [summary_terms(s) for s in summaries]

    def close(self) -> None:
        pass


def summary_terms(summary) -> dict:
    """What evolution needs of a creature's run summary (plain values, for the cluster too)."""
    swim = summary.swim or {}
    return dict(error=summary.error, distance=swim.get("distance", float("nan")),
                bending_energy=swim.get("bending_energy", float("nan")),
                energy_loss=swim.get("energy_loss", float("nan")),
                fitness=swim.get("fitness", float("nan")))


def evaluate(genome: Genome, vectors: np.ndarray, generation: int, evaluator,
             reference: dict | None, label: str) -> list[Evaluation]:
    """Evaluate creatures (scaled genomes, (n, G)) as one batched run: their raw eq. 13 terms,
    and the fitness the optimizer sees (normalised by ``reference``, the initial creature's
    terms, unless fitness.normalise = none). Infeasible genomes cost no simulation."""
    results, scenes, where = [], [], []
    for k, x in enumerate(vectors):
        try:
            scene = genome.scene_of(x)
        except SceneError as err:
            results.append(Evaluation(generation, np.array(x), False, str(err)))
            continue
        results.append(Evaluation(generation, np.array(x), True, stroke=genome.stroke(x)))
        scenes.append(scene)
        where.append(k)
    if scenes:
        t0 = time.perf_counter()
        terms = evaluator.run(scenes, label)
        share = (time.perf_counter() - t0) / len(scenes)
        for k, t in zip(where, terms):
            r = results[k]
            r.wall_time = share
            if t["error"]:
                r.feasible, r.reason = False, f"stopped: {t['error']}"
                continue
            r.distance, r.bending_energy, r.energy_loss = (t["distance"], t["bending_energy"],
                                                           t["energy_loss"])
            r.raw_fitness = t["fitness"]
            r.fitness = scaled_fitness(r, genome.scene, reference)
    return results


def scaled_fitness(r: Evaluation, scene: Scene, reference: dict | None) -> float:
    """Eq. 13 as the optimizer sees it: w_v D / |D_0| - w_b E^b / E^b_0 - w_e E^l / E^l_0 with
    the initial creature's terms (fitness.normalise = initial; a zero weight skips its term),
    or eq. 13 in SI units (none)."""
    w = scene.fitness
    if w.normalise == "none" or reference is None:
        return r.raw_fitness
    total = 0.0
    for weight, value, ref, sign in ((w.w_v, r.distance, abs(reference["distance"]), 1.0),
                                     (w.w_b, r.bending_energy, reference["bending_energy"], -1.0),
                                     (w.w_e, r.energy_loss, reference["energy_loss"], -1.0)):
        if weight != 0.0:
            total += sign * weight * value / ref
    return float(total)


def check_reference(reference: Evaluation, scene: Scene) -> dict:
    """The initial creature's terms, which the normalised fitness divides by."""
    if not reference.feasible:
        raise EvolutionError(f"the initial creature cannot be evaluated ({reference.reason})")
    terms = dict(distance=reference.distance, bending_energy=reference.bending_energy,
                 energy_loss=reference.energy_loss, raw_fitness=reference.raw_fitness)
    w = scene.fitness
    if w.normalise == "initial":
        for name, weight in (("distance", w.w_v), ("bending_energy", w.w_b),
                             ("energy_loss", w.w_e)):
            if weight != 0.0 and not abs(terms[name]) > 0.0:
                raise EvolutionError(f"fitness.normalise = initial divides by the initial "
                                     f"creature's {name}, which is {terms[name]}: set "
                                     "fitness.normalise = none (or its weight to 0)")
    return terms


class Evolution:
    """An evolution in ``out``: its scene (with [evolve]), seed, device and evaluator; ``run()``
    goes generation by generation, writing evolve.h5 and the checkpoint after each."""

    def __init__(self, scene: Scene, out: Path, device: str = "cpu", seed: int = 0,
                 evaluator=None, progress: bool = True):
        self.scene, self.out, self.device, self.seed = scene, Path(out), device, seed
        self.settings = scene.evolve or Evolve()
        self.genome = Genome(scene)
        self.evaluator = evaluator or LocalEvaluator(device, progress)
        self.progress = progress
        self.rng = np.random.default_rng(seed)
        self.optimizer = OPTIMIZERS[self.settings.optimizer](self.genome, self.settings,
                                                             self.rng)
        self.records: list[Evaluation] = []
        self.generations: list[dict] = []
        self.reference = None
        self.reference_record = None
        self.generation = -1      # the last generation done
        self.wall = 0.0

    # ---------------------------------------------------------------------------- the loop
    def run(self, generations: int | None = None) -> dict:
        """Evolve until the population's fitness lies within the tolerance or ``generations``
        (default evolve.generations) generations of children have been evaluated."""
        limit = self.settings.generations if generations is None else generations
        self.out.mkdir(parents=True, exist_ok=True)
        if self.generation < 0:
            self._first_generation()
        while self.generation < limit and not converged(self.optimizer.fitness,
                                                       self.settings.tolerance):
            t0 = time.perf_counter()
            g = self.generation + 1
            children = self.optimizer.ask()
            results = evaluate(self.genome, children, g, self.evaluator, self.reference,
                               f"generation {g}/{limit}")
            self.optimizer.tell(children, np.array([r.fitness for r in results]))
            self._finish_generation(g, results, time.perf_counter() - t0, limit)
        return self.summary()

    def _first_generation(self) -> None:
        t0 = time.perf_counter()
        vectors = self.optimizer.initial()
        everyone = np.vstack([self.genome.initial()[None, :], vectors])
        results = evaluate(self.genome, everyone, 0, self.evaluator, None,
                           f"generation 0/{self.settings.generations}")
        self.reference_record = results[0]
        self.reference_record.generation = -1   # the initial creature, for the normalisation
        self.reference = check_reference(results[0], self.scene)
        for r in results:
            if r.feasible:
                r.fitness = scaled_fitness(r, self.scene, self.reference)
        self.reference_record.fitness = scaled_fitness(results[0], self.scene, self.reference)
        self.optimizer.start(vectors, np.array([r.fitness for r in results[1:]]))
        self.records.append(self.reference_record)
        self._finish_generation(0, results[1:], time.perf_counter() - t0,
                                self.settings.generations)

    def _finish_generation(self, g: int, results: list, wall: float, limit: int) -> None:
        self.records += results
        self.generation = g
        self.wall += wall
        f = self.optimizer.fitness
        finite = f[np.isfinite(f)]
        stats = dict(generation=g, best=float(finite.max()) if len(finite) else -math.inf,
                     mean=float(finite.mean()) if len(finite) else -math.inf,
                     worst=float(f.min()), step_size=float(self.optimizer.step_size),
                     evaluations=len(self.records), wall_time=self.wall,
                     infeasible=int(sum(not r.feasible for r in results)))
        self.generations.append(stats)
        self.write()
        self.checkpoint()
        if self.progress:
            rate = len(results) / wall if wall > 0 else float("nan")
            left = (limit - g) * wall
            spread = (stats["best"] - stats["worst"]) / abs(stats["best"]) if stats["best"] else 0
            print(f"generation {g}/{limit}: best {stats['best']:.5g}, mean {stats['mean']:.5g}, "
                  f"spread {100 * spread:.1f}%, {'T' if self.settings.optimizer == 'ga' else 'sigma'}"
                  f" {stats['step_size']:.3g}, {stats['infeasible']} infeasible, {rate:.2f} "
                  f"evaluations/s, eta {_clock(left)}", flush=True)

    # ---------------------------------------------------------------------------- results
    def best(self) -> Evaluation | None:
        feasible = [r for r in self.records if r.feasible]
        return max(feasible, key=lambda r: r.fitness) if feasible else None

    def summary(self) -> dict:
        best = self.best()
        return dict(generations=self.generation, evaluations=len(self.records),
                    converged=converged(self.optimizer.fitness, self.settings.tolerance),
                    best=best, initial=self.reference_record, wall_time=self.wall)

    def write(self) -> None:
        """evolve.h5, rewritten whole (and atomically) from the records."""
        path = self.out / "evolve.h5"
        tmp = path.with_suffix(".h5.tmp")
        rec = self.records
        genes = len(self.genome)
        with h5py.File(tmp, "w") as f:
            f.attrs["scene"] = scene_to_toml(self.scene)
            f.attrs["optimizer"] = self.settings.optimizer
            f.attrs["seed"] = self.seed
            f.attrs["device"] = self.device
            f.attrs["jellywarp_version"] = jellywarp.__version__
            f.attrs["warp_version"] = _warp_version()
            f.attrs["numpy_version"] = np.__version__
            if self.settings.optimizer == "cmaes":
                import cma
                f.attrs["cma_version"] = cma.__version__
            for k, v in asdict(self.settings).items():
                f.attrs[f"evolve.{k}"] = json.dumps(v) if isinstance(v, tuple) else v
            f.attrs["fitness.normalise"] = self.scene.fitness.normalise
            f.attrs["fitness.weights"] = [self.scene.fitness.w_v, self.scene.fitness.w_b,
                                          self.scene.fitness.w_e]
            f.attrs["gene_names"] = self.genome.names
            f.attrs["gene_lower"] = [g.lower for g in self.genome.genes]
            f.attrs["gene_upper"] = [g.upper for g in self.genome.genes]
            f.attrs["generations_done"] = self.generation
            f.attrs["converged"] = converged(self.optimizer.fitness, self.settings.tolerance)
            c = f.create_group("creatures")
            c["generation"] = np.array([r.generation for r in rec], dtype=np.int32)
            c["genome"] = np.array([r.genome for r in rec]).reshape(len(rec), genes)
            c["genes"] = np.array([self.genome.values(r.genome) for r in rec]).reshape(len(rec),
                                                                                      genes)
            for name in ("fitness", "raw_fitness", "distance", "bending_energy", "energy_loss",
                         "wall_time"):
                c[name] = np.array([getattr(r, name) for r in rec], dtype=np.float64)
            c["feasible"] = np.array([r.feasible for r in rec], dtype=bool)
            c["reason"] = np.array([r.reason for r in rec], dtype=h5py.string_dtype())
            gen = f.create_group("generations")
            for name in ("generation", "best", "mean", "worst", "step_size", "evaluations",
                         "wall_time", "infeasible"):
                gen[name] = np.array([s[name] for s in self.generations])
            if self.reference_record is not None:
                ref = f.create_group("initial")
                for name in ("distance", "bending_energy", "energy_loss", "raw_fitness",
                             "fitness"):
                    ref.attrs[name] = getattr(self.reference_record, name)
            best = self.best()
            if best is not None:
                f.attrs["best_fitness"] = best.fitness
                f.attrs["best_raw_fitness"] = best.raw_fitness
                f.attrs["best_genes"] = self.genome.values(best.genome)
        os.replace(tmp, path)

    def write_best(self) -> Path | None:
        """best.toml: the best creature as a complete scene (`jellywarp run` takes it as is)."""
        best = self.best()
        if best is None:
            return None
        scene = self.genome.scene_of(best.genome)
        from jellywarp.scene import with_value
        scene = with_value(scene, "name", f"{self.scene.name}_best")
        path = self.out / "best.toml"
        path.write_text(f"# the best creature of {self.out / 'evolve.h5'}: generation "
                        f"{best.generation}, fitness {best.fitness!r} (raw eq. 13 "
                        f"{best.raw_fitness!r})\n" + scene_to_toml(scene))
        return path

    # ---------------------------------------------------------------------------- checkpoint
    def checkpoint(self) -> None:
        """The whole state after a generation (optimizer and its random generator, records),
        written atomically."""
        state = dict(version=CHECKPOINT_VERSION, scene=scene_to_toml(self.scene), seed=self.seed,
                     device=self.device, optimizer=self.optimizer, records=self.records,
                     generations=self.generations, reference=self.reference,
                     reference_record=self.reference_record, generation=self.generation,
                     wall=self.wall)
        tmp = self.out / (CHECKPOINT + ".tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(state, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.out / CHECKPOINT)

    @classmethod
    def resume(cls, out: Path, evaluator=None, progress: bool = True,
               device: str | None = None) -> "Evolution":
        """The evolution in ``out``, at the state of its last finished generation."""
        path = Path(out) / CHECKPOINT
        if not path.is_file():
            raise SceneError(f"--resume {out}: no {CHECKPOINT} there (not an evolution, or "
                             "killed before its first generation ended: start it again)")
        with open(path, "rb") as fh:
            state = pickle.load(fh)
        if state.get("version") != CHECKPOINT_VERSION:
            raise SceneError(f"--resume {out}: its checkpoint is of version "
                             f"{state.get('version')}, this jellywarp reads {CHECKPOINT_VERSION}")
        import tomllib
        scene = check_scene(tomllib.loads(state["scene"]))
        run = cls(scene, out, device or state["device"], state["seed"], evaluator, progress)
        run.optimizer = state["optimizer"]
        run.genome = run.optimizer.genome
        for name in ("records", "generations", "reference", "reference_record", "generation",
                     "wall"):
            setattr(run, name, state[name])
        return run


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def _warp_version() -> str:
    import warp as wp
    return wp.config.version


def evolve_command(args) -> int:
    """`jellywarp evolve SCENE ...` and `jellywarp evolve --resume DIR`."""
    from jellywarp.devices import check_device
    from jellywarp.scene import load_scene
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
        if args.device and args.device != _stored_device(args.resume):
            print(f"evolve: note: resuming on {args.device}, not on "
                  f"{_stored_device(args.resume)}: the results will differ in their last bits "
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
            from jellywarp.scene import with_values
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
        print(f"jellywarp: error: {err}")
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
    from jellywarp.plots import plot_evolution
    for path in plot_evolution(run.out / "evolve.h5", run.out):
        print(f"wrote {path}")
    print(f"wrote {run.out / 'evolve.h5'} and {run.out / CHECKPOINT}")
    return 0


def _stored_device(out) -> str:
    with open(Path(out) / CHECKPOINT, "rb") as fh:
        return pickle.load(fh)["device"]


def _evaluator(args, device):
    if getattr(args, "cluster", None):
        from jellywarp.cluster import RayEvaluator
        return RayEvaluator(args.cluster, device or "cpu")
    return None
