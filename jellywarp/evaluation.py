"""A generation's creatures evaluated (paper sec. 5-7), and the fitness an evolution ranks by.

``evaluate`` runs the creatures as one batched run on the chosen device (``LocalEvaluator``; or
spread over a Ray cluster's devices, jellywarp.cluster): every creature swims ``evolve.cycles``
cycles from rest. A creature whose genome leaves its bounds or whose stroke folds the contour is
infeasible before any simulation; one whose run stops on a check is infeasible after it; both
are recorded with the reason and rank last.

The fitness is eq. 13 with the scene's weights, its terms divided by the initial creature's
(``fitness.normalise = "initial"``, the default: in SI units the time-mean bending energy, about
0.19 for aurelia, outweighs a distance of a few millimetres by orders of magnitude; see
``normalised_fitness``) or in SI units (``"none"``); the raw D, E^b and E^l are always recorded.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from jellywarp.genome import Genome
from jellywarp.run import run_batch
from jellywarp.scene import Scene, SceneError

# what the normalised fitness is, in words (stored beside it in run.h5 and evolve.h5's readers)
NORMALISED_DEFINITION = ("eq. 13 with each term divided by the initial creature's: w_v D / |D_0| "
                         "- w_b E^b / E^b_0 - w_e E^l / E^l_0 (a term of weight 0 left out), "
                         "D_0, E^b_0, E^l_0 the initial creature's terms over the same cycles; "
                         "the fitness an evolution with fitness.normalise = initial ranks by")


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


def normalised_fitness(terms: dict, weights, reference: dict) -> float:
    """Eq. 13 normalised (NORMALISED_DEFINITION): w_v D / |D_0| - w_b E^b / E^b_0 - w_e E^l /
    E^l_0 of ``terms`` (distance, bending_energy, energy_loss) with ``weights`` (w_v, w_b,
    w_e) and ``reference``, the initial creature's terms; a zero weight skips its term."""
    w_v, w_b, w_e = weights
    total = 0.0
    for weight, name, ref, sign in ((w_v, "distance", abs(reference["distance"]), 1.0),
                                    (w_b, "bending_energy", reference["bending_energy"], -1.0),
                                    (w_e, "energy_loss", reference["energy_loss"], -1.0)):
        if weight != 0.0:
            total += sign * weight * terms[name] / ref
    return float(total)


def scaled_fitness(r: Evaluation, scene: Scene, reference: dict | None) -> float:
    """Eq. 13 as the optimizer sees it: normalised by the initial creature's terms
    (fitness.normalise = initial, ``normalised_fitness``), or in SI units (none)."""
    w = scene.fitness
    if w.normalise == "none" or reference is None:
        return r.raw_fitness
    terms = dict(distance=r.distance, bending_energy=r.bending_energy,
                 energy_loss=r.energy_loss)
    return normalised_fitness(terms, (w.w_v, w.w_b, w.w_e), reference)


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
