"""An evolution's files (README.md, "Evolution"): ``evolve.h5`` (every creature evaluated, the
generations, the settings), ``best.toml`` (the best creature as a complete scene) and
``checkpoint.pkl`` (the whole state after the last generation), written atomically; and what a
later run of one of its creatures reads back: the initial creature's terms, which its
normalised fitness divides by."""

import json
import math
import os
import pickle
import tomllib
from dataclasses import asdict
from pathlib import Path

import h5py
import numpy as np
import warp as wp

import jellywarp
from jellywarp.evaluation import NORMALISED_DEFINITION, normalised_fitness
from jellywarp.optimize import converged
from jellywarp.output import write_normalised_fitness
from jellywarp.scene import Scene, SceneError, scene_to_toml, with_value

CHECKPOINT = "checkpoint.pkl"
CHECKPOINT_VERSION = 1
EVOLVE_H5 = "evolve.h5"

# what a creature's own stroke and length change, and what does not touch its terms: the keys a
# run may differ in from its evolution's scene and still be scored against its initial creature
CREATURE_KEYS = ("name", "bell.contracted_controls", "bell.t_cont", "bell.t_exp", "time.end")
UNSCORED_SECTIONS = ("render", "evolve")


def write_evolve_h5(evolution) -> Path:
    """``evolution.out/evolve.h5``, rewritten whole (and atomically) from its records."""
    path = evolution.out / EVOLVE_H5
    tmp = path.with_suffix(".h5.tmp")
    rec, genome, settings, scene = (evolution.records, evolution.genome, evolution.settings,
                                    evolution.scene)
    genes = len(genome)
    with h5py.File(tmp, "w") as f:
        f.attrs["scene"] = scene_to_toml(scene)
        f.attrs["optimizer"] = settings.optimizer
        f.attrs["seed"] = evolution.seed
        f.attrs["device"] = evolution.device
        f.attrs["jellywarp_version"] = jellywarp.__version__
        f.attrs["warp_version"] = wp.config.version
        f.attrs["numpy_version"] = np.__version__
        if settings.optimizer == "cmaes":
            import cma   # optional: installed for CMA-ES only
            f.attrs["cma_version"] = cma.__version__
        for k, v in asdict(settings).items():
            f.attrs[f"evolve.{k}"] = json.dumps(v) if isinstance(v, tuple) else v
        f.attrs["fitness.normalise"] = scene.fitness.normalise
        f.attrs["fitness.weights"] = [scene.fitness.w_v, scene.fitness.w_b, scene.fitness.w_e]
        f.attrs["gene_names"] = genome.names
        f.attrs["gene_lower"] = [g.lower for g in genome.genes]
        f.attrs["gene_upper"] = [g.upper for g in genome.genes]
        f.attrs["generations_done"] = evolution.generation
        f.attrs["converged"] = converged(evolution.optimizer.fitness, settings.tolerance)
        c = f.create_group("creatures")
        c["generation"] = np.array([r.generation for r in rec], dtype=np.int32)
        c["genome"] = np.array([r.genome for r in rec]).reshape(len(rec), genes)
        c["genes"] = np.array([genome.values(r.genome) for r in rec]).reshape(len(rec), genes)
        for name in ("fitness", "raw_fitness", "distance", "bending_energy", "energy_loss",
                     "wall_time"):
            c[name] = np.array([getattr(r, name) for r in rec], dtype=np.float64)
        c["feasible"] = np.array([r.feasible for r in rec], dtype=bool)
        c["reason"] = np.array([r.reason for r in rec], dtype=h5py.string_dtype())
        gen = f.create_group("generations")
        for name in ("generation", "best", "mean", "worst", "step_size", "evaluations",
                     "wall_time", "infeasible"):
            gen[name] = np.array([s[name] for s in evolution.generations])
        if evolution.reference_record is not None:
            ref = f.create_group("initial")
            for name in ("distance", "bending_energy", "energy_loss", "raw_fitness", "fitness"):
                ref.attrs[name] = getattr(evolution.reference_record, name)
        best = evolution.best()
        if best is not None:
            f.attrs["best_fitness"] = best.fitness
            f.attrs["best_raw_fitness"] = best.raw_fitness
            f.attrs["best_genes"] = genome.values(best.genome)
    os.replace(tmp, path)
    return path


def write_best_toml(evolution) -> Path | None:
    """best.toml: the best creature as a complete scene (`jellywarp run` takes it as is)."""
    best = evolution.best()
    if best is None:
        return None
    scene = evolution.genome.scene_of(best.genome)
    scene = with_value(scene, "name", f"{evolution.scene.name}_best")
    path = evolution.out / "best.toml"
    path.write_text(f"# the best creature of {evolution.out / EVOLVE_H5}: generation "
                    f"{best.generation}, fitness {best.fitness!r} (raw eq. 13 "
                    f"{best.raw_fitness!r})\n" + scene_to_toml(scene))
    return path


def save_checkpoint(out: Path, state: dict) -> None:
    """``out/checkpoint.pkl``: ``state`` (an evolution's whole state after a generation)
    pickled, written atomically."""
    tmp = out / (CHECKPOINT + ".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(dict(state, version=CHECKPOINT_VERSION), fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, out / CHECKPOINT)


def load_checkpoint(out: Path) -> dict:
    """The state pickled in ``out/checkpoint.pkl``; SceneError when there is none or it is of
    another version."""
    path = Path(out) / CHECKPOINT
    if not path.is_file():
        raise SceneError(f"--resume {out}: no {CHECKPOINT} there (not an evolution, or "
                         "killed before its first generation ended: start it again)")
    with open(path, "rb") as fh:
        state = pickle.load(fh)
    if state.get("version") != CHECKPOINT_VERSION:
        raise SceneError(f"--resume {out}: its checkpoint is of version "
                         f"{state.get('version')}, this jellywarp reads {CHECKPOINT_VERSION}")
    return state


def stored_device(out: Path) -> str:
    """The device the evolution in ``out`` was run on (its checkpoint's)."""
    with open(Path(out) / CHECKPOINT, "rb") as fh:
        return pickle.load(fh)["device"]


def evolution_file(path: Path) -> Path:
    """``path`` itself, or ``path/evolve.h5`` for a folder."""
    path = Path(path)
    return path / EVOLVE_H5 if path.is_dir() else path


def initial_terms(path: Path, scene: Scene) -> tuple[dict | None, str]:
    """What a run of ``scene`` is scored against by the evolution in ``path`` (evolve.h5 or its
    folder): (dict(reference=the initial creature's D, E^b, E^l, weights=(w_v, w_b, w_e),
    cycles, evolution=the file), "") when ``scene`` is a creature of it, else (None, why not):
    the evolution ranks in SI units, or the scene differs from the evolution's in more than the
    creature's stroke (CREATURE_KEYS, and the [render] and [evolve] sections), or it does not
    swim the evolution's evolve.cycles cycles."""
    path = evolution_file(path)
    if not path.is_file():
        raise SceneError(f"--evolution {path}: no such file")
    with h5py.File(path, "r") as f:
        if "initial" not in f or f.attrs.get("fitness.normalise") is None:
            return None, f"{path} holds no initial creature's terms"
        normalise = f.attrs["fitness.normalise"]
        weights = tuple(float(w) for w in f.attrs["fitness.weights"])
        reference = {k: float(f["initial"].attrs[k]) for k in ("distance", "bending_energy",
                                                                "energy_loss")}
        evolved = tomllib.loads(f.attrs["scene"])
    if normalise != "initial":
        return None, f"{path} ranks by eq. 13 in SI units (fitness.normalise = {normalise})"
    mine, theirs = _flat(tomllib.loads(scene_to_toml(scene))), _flat(evolved)
    differ = sorted(k for k in set(mine) | set(theirs) if k not in CREATURE_KEYS
                    and k.split(".")[0] not in UNSCORED_SECTIONS and mine.get(k) != theirs.get(k))
    if differ:
        return None, (f"the scene differs from that evolution's in {', '.join(differ)}, not only "
                      "in the creature's stroke")
    cycles = int(evolved.get("evolve", {}).get("cycles", 0))
    period = scene.bell.t_cont + scene.bell.t_exp
    if not math.isclose(scene.time.end, cycles * period, rel_tol=1e-9):
        return None, (f"the run swims {scene.time.end / period:.4g} cycles, that evolution's "
                      f"creatures {cycles} (time.end = evolve.cycles x (t_cont + t_exp))")
    return dict(reference=reference, weights=weights, cycles=cycles, evolution=str(path)), ""


def _flat(tree: dict, prefix: str = "") -> dict:
    """A TOML tree's values by dotted key."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def store_run_fitness(run_h5: Path, scene: Scene, swim: dict, evolution: Path) -> tuple:
    """A finished run of ``scene`` (its swim results ``swim``) scored as the evolution in
    ``evolution`` scores its creatures: its normalised fitness added to ``run_h5``
    (output.write_normalised_fitness). Returns (the value, "") or (None, why it has none)."""
    found, why = initial_terms(evolution, scene)
    if found is None:
        return None, why
    value = normalised_fitness(swim, found["weights"], found["reference"])
    write_normalised_fitness(run_h5, value, NORMALISED_DEFINITION, **found)
    return value, ""
