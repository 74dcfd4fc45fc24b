"""An evolution (paper sec. 5-7): a population of creatures evolved generation by generation to
maximise eq. 13, each generation evaluated as one batched run (jellywarp.evaluation), by the
paper's genetic algorithm or CMA-ES (jellywarp.optimize), on the genes of jellywarp.genome.

After each generation it rewrites its files in its folder (jellywarp.evolve_store):
``evolve.h5`` and ``checkpoint.pkl``, the optimizer's whole state, which ``Evolution.resume``
continues from (a run killed after its first generation and resumed ends as one never stopped;
the same seed on the same device gives the same evolution). The command is
jellywarp.evolve_command.
"""

import math
import time
import tomllib
from pathlib import Path

import numpy as np

from jellywarp.evaluation import (Evaluation, LocalEvaluator, check_reference, evaluate,
                                  scaled_fitness)
# jellywarp.cluster imports summary_terms from here; its home is jellywarp.evaluation
from jellywarp.evaluation import summary_terms  # noqa: F401
from jellywarp.evolve_store import (load_checkpoint, save_checkpoint, write_best_toml,
                                    write_evolve_h5)
from jellywarp.genome import Genome
from jellywarp.optimize import OPTIMIZERS, converged
from jellywarp.scene import Evolve, Scene, check_scene, scene_to_toml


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
            step = "T" if self.settings.optimizer == "ga" else "sigma"
            print(f"generation {g}/{limit}: best {stats['best']:.5g}, mean {stats['mean']:.5g}, "
                  f"spread {100 * spread:.1f}%, {step} {stats['step_size']:.3g}, "
                  f"{stats['infeasible']} infeasible, {rate:.2f} evaluations/s, eta "
                  f"{_clock(left)}", flush=True)

    # ---------------------------------------------------------------------------- results
    def best(self) -> Evaluation | None:
        feasible = [r for r in self.records if r.feasible]
        return max(feasible, key=lambda r: r.fitness) if feasible else None

    def summary(self) -> dict:
        best = self.best()
        return dict(generations=self.generation, evaluations=len(self.records),
                    converged=converged(self.optimizer.fitness, self.settings.tolerance),
                    best=best, initial=self.reference_record, wall_time=self.wall)

    # ---------------------------------------------------------------------------- files
    def write(self) -> Path:
        """evolve.h5, rewritten whole (and atomically) from the records."""
        return write_evolve_h5(self)

    def write_best(self) -> Path | None:
        """best.toml: the best creature as a complete scene (`jellywarp run` takes it as is)."""
        return write_best_toml(self)

    def checkpoint(self) -> None:
        """The whole state after a generation (optimizer and its random generator, records),
        written atomically."""
        save_checkpoint(self.out, dict(
            scene=scene_to_toml(self.scene), seed=self.seed, device=self.device,
            optimizer=self.optimizer, records=self.records, generations=self.generations,
            reference=self.reference, reference_record=self.reference_record,
            generation=self.generation, wall=self.wall))

    @classmethod
    def resume(cls, out: Path, evaluator=None, progress: bool = True,
               device: str | None = None) -> "Evolution":
        """The evolution in ``out``, at the state of its last finished generation."""
        state = load_checkpoint(out)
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
