"""Evolution (paper sec. 5): the GA's Boltzmann selection, both optimizers on an analytic
fitness, infeasible creatures, checkpoint and resume after kill -9, best.toml, the refusals, and
a generation spread over a local Ray cluster."""

import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from jellywarp.cli import main
from jellywarp.evaluation import (Evaluation, EvolutionError, LocalEvaluator, check_reference,
                                  evaluate, normalised_fitness, scaled_fitness)
from jellywarp.evolve import Evolution
from jellywarp.evolve_store import CHECKPOINT, initial_terms
from jellywarp.genome import Genome
from jellywarp.optimize import OPTIMIZERS, boltzmann_accept, converged
from jellywarp.plots import fitness_figure, genes_figure, read_evolution
from jellywarp.scene import load_scene, scene_to_toml, with_value

ROOT = Path(__file__).resolve().parent.parent
SMALL = ROOT / "scenes" / "aurelia_small.toml"
TINY = ["domain.resolution=[32, 32]", "evolve.population=4", "evolve.cycles=1"]


def test_at_zero_temperature_a_worse_child_never_replaces_its_parent_and_at_large_it_may():
    """Boltzmann trials: T = 0 keeps the fitter; at T the child wins with probability
    1 / (1 + exp((f_parent - f_child) / T)) (20000 trials, within four standard deviations);
    an infeasible child never wins, an infeasible parent always loses."""
    rng = np.random.default_rng(7)
    assert not any(boltzmann_accept(0.9, 1.0, 0.0, rng) for _ in range(1000))
    assert all(boltzmann_accept(1.1, 1.0, 0.0, rng) for _ in range(1000))
    for delta, temperature in ((-0.1, 0.1), (-0.3, 0.1), (0.2, 0.5), (-1.0, 100.0)):
        p = 1.0 / (1.0 + np.exp(-delta / temperature))
        n = 20000
        wins = sum(boltzmann_accept(1.0 + delta, 1.0, temperature, rng) for _ in range(n))
        assert abs(wins / n - p) < 4 * np.sqrt(p * (1 - p) / n), (delta, temperature)
    assert not boltzmann_accept(-np.inf, 1.0, 10.0, rng)
    assert boltzmann_accept(-5.0, -np.inf, 0.0, rng)


class BowlGenome:
    """A stand-in genome for an analytic fitness: three genes, the initial creature at 0.2."""

    def __init__(self, settings):
        self.settings = settings

    def initial(self):
        return np.full(3, 0.2)

    def distortions(self, count, rng):
        shift = rng.uniform(-1, 1, (count, 3)) * self.settings.distortion
        return np.clip(self.initial() + shift, 0.0, 1.0)


@pytest.mark.parametrize("name, generations, tolerance", [("ga", 80, 0.05), ("cmaes", 80, 1e-3)])
def test_both_optimizers_find_the_top_of_a_quadratic_bowl(name, generations, tolerance):
    """f = -|x - x*|^2 with x* = (0.7, 0.3, 0.55): from 0.2, population 10, within the budget the
    best creature lies within the tolerance of x* in every gene (the GA's precision is its
    mutation's; measured within 0.012 and 6e-7)."""
    optimum = np.array([0.7, 0.3, 0.55])
    settings = SimpleNamespace(population=10, distortion=0.3, crossover=0.9, mutation=0.1,
                               temperature=1.0, cooling=0.9, sigma=0.3)
    fitness = lambda x: -np.sum((np.asarray(x) - optimum) ** 2, axis=1)
    opt = OPTIMIZERS[name](BowlGenome(settings), settings, np.random.default_rng(3))
    x = opt.initial()
    opt.start(x, fitness(x))
    for _ in range(generations):
        children = opt.ask()
        opt.tell(children, fitness(children))
    best = opt.population[np.argmax(opt.fitness)]
    np.testing.assert_allclose(best, optimum, atol=tolerance)


def test_at_zero_temperature_without_crossover_no_member_of_the_population_gets_worse():
    """Each child is tried against its own parent: at T = 0 a slot's fitness never drops, and
    it rises where its child was fitter."""
    settings = SimpleNamespace(population=8, distortion=0.3, crossover=0.0, mutation=0.2,
                               temperature=0.0, cooling=0.9, sigma=0.3)
    fitness = lambda x: -np.sum((np.asarray(x) - 0.6) ** 2, axis=1)
    opt = OPTIMIZERS["ga"](BowlGenome(settings), settings, np.random.default_rng(5))
    x = opt.initial()
    opt.start(x, fitness(x))
    rose = 0
    for _ in range(20):
        before = opt.fitness.copy()
        children = opt.ask()
        opt.tell(children, fitness(children))
        assert np.all(opt.fitness >= before)
        rose += int(np.count_nonzero(opt.fitness > before))
    assert rose > 0


def test_the_normalised_fitness_and_its_reference():
    """The initial creature scores w_v - w_b - w_e; normalise = none keeps eq. 13 in SI units; a
    weighted term the initial creature lacks is refused, an unweighted one is skipped."""
    scene = load_scene(SMALL)
    initial = Evaluation(0, np.zeros(3), True, distance=0.005, bending_energy=0.2,
                         energy_loss=4e-4, raw_fitness=-0.058)
    ref = check_reference(initial, scene)
    assert scaled_fitness(initial, scene, ref) == pytest.approx(0.4 - 0.3 - 0.3)
    other = Evaluation(1, np.zeros(3), True, distance=0.01, bending_energy=0.1,
                       energy_loss=4e-4, raw_fitness=0.1)
    assert scaled_fitness(other, scene, ref) == pytest.approx(0.8 - 0.15 - 0.3)
    raw = load_scene(SMALL, ["fitness.normalise=none"])
    assert scaled_fitness(other, raw, ref) == 0.1
    still = Evaluation(0, np.zeros(3), True, distance=0.0, bending_energy=0.0,
                       energy_loss=0.0, raw_fitness=0.0)
    with pytest.raises(EvolutionError, match="distance"):
        check_reference(still, scene)
    speed = load_scene(SMALL, ["fitness.w_b=0.0", "fitness.w_e=0.0"])
    moving = Evaluation(0, np.zeros(3), True, distance=0.005, bending_energy=0.0,
                        energy_loss=0.0, raw_fitness=0.002)
    assert scaled_fitness(moving, speed, check_reference(moving, speed)) == pytest.approx(0.4)


def test_a_run_is_scored_against_an_evolutions_initial_creature_only_as_one_of_its_creatures(
        tmp_path):
    """initial_terms: a creature of the evolution's scene (any stroke, its evolve.cycles) gets
    the initial creature's terms; another grid, another length or an SI-unit evolution none."""
    scene = load_scene(SMALL, TINY)
    genome = Genome(scene)
    path = tmp_path / "evolve.h5"
    with h5py.File(path, "w") as f:
        f.attrs["scene"] = scene_to_toml(scene)
        f.attrs["fitness.normalise"] = "initial"
        f.attrs["fitness.weights"] = [0.4, 0.3, 0.3]
        f.create_group("initial").attrs.update(dict(distance=-0.002, bending_energy=0.2,
                                                    energy_loss=4e-4))
    other = genome.scene_of(genome.distortions(1, np.random.default_rng(2))[0])
    assert other.bell != scene.bell
    found, why = initial_terms(tmp_path, other)
    assert why == "" and found["cycles"] == 1 and found["weights"] == (0.4, 0.3, 0.3)
    assert found["reference"] == dict(distance=-0.002, bending_energy=0.2, energy_loss=4e-4)
    terms = dict(distance=0.004, bending_energy=0.1, energy_loss=4e-4)
    assert normalised_fitness(terms, found["weights"], found["reference"]) == pytest.approx(
        0.4 * 2 - 0.3 * 0.5 - 0.3)
    longer = with_value(other, "time.end", 3 * other.time.end)
    assert initial_terms(path, longer)[0] is None and "3 cycles" in initial_terms(path, longer)[1]
    finer = with_value(other, "domain.resolution", [40, 40])
    assert "domain.resolution" in initial_terms(path, finer)[1]
    with h5py.File(path, "a") as f:
        f.attrs["fitness.normalise"] = "none"
    assert "SI units" in initial_terms(path, other)[1]


def test_the_fitness_plot_draws_the_initial_creature_and_the_genes_plot_has_a_colour_bar():
    scene = load_scene(SMALL)
    genome = Genome(scene)
    fitness = np.array([-0.2, -0.1, -np.inf, 0.0, 0.05])
    evo = dict(scene=scene, optimizer="ga", names=genome.names, best_genes=None,
               initial_fitness=-0.2,
               generations=dict(generation=np.array([0, 1]), best=np.array([-0.1, 0.05]),
                                mean=np.array([-0.1, 0.025]), worst=np.array([-np.inf, 0.0])),
               creatures=dict(generation=np.array([-1, 0, 0, 1, 1]), fitness=fitness,
                              genes=np.tile(genome.values(genome.initial()), (5, 1)),
                              feasible=np.isfinite(fitness)))
    fig = fitness_figure(evo)
    marked = [line for line in fig.axes[0].get_lines() if "initial creature" in line.get_label()]
    assert len(marked) == 1
    assert list(marked[0].get_xdata()) == [-1] and list(marked[0].get_ydata()) == [-0.2]
    assert any("initial creature" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    fig = genes_figure(evo)
    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(bars) == 1 and bars[0].get_ylabel() == "fitness (eq. 13, initial scale)"
    assert bars[0].get_ylim() == pytest.approx((-0.2, 0.05))   # one scale, the initial included
    assert len(fig.axes) == len(genome.names) + 1


def test_the_paper_stopping_rule():
    assert converged(np.array([1.0, 0.95, 0.91]), 0.1)
    assert not converged(np.array([1.0, 0.95, 0.89]), 0.1)
    assert not converged(np.array([1.0, -np.inf]), 0.1)


class CountingEvaluator(LocalEvaluator):
    def __init__(self):
        super().__init__("cpu", progress=False)
        self.seen = 0

    def run(self, scenes, label):
        self.seen += len(scenes)
        return super().run(scenes, label)


def test_infeasible_creatures_cost_no_simulation_are_recorded_with_why_and_rank_last():
    scene = load_scene(SMALL, TINY + ["evolve.control_range=0.04", "time.end=0.1"])
    genome = Genome(scene)
    ok = genome.initial()
    outside = ok.copy()
    outside[0] = 1.2
    folded = ok.copy()
    folded[:2] = [0.0, 0.5]      # d0.x = -0.005: the margins cross the axis
    counter = CountingEvaluator()
    results = evaluate(genome, np.array([ok, outside, folded]), 0, counter, None, "test")
    assert counter.seen == 1
    assert results[0].feasible and np.isfinite(results[0].fitness)
    assert not results[1].feasible and "outside its bounds: d0.x" in results[1].reason
    assert not results[2].feasible and "folds the contour" in results[2].reason
    assert results[1].fitness == results[2].fitness == -np.inf
    assert not boltzmann_accept(results[1].fitness, results[0].fitness, 1e9,
                                np.random.default_rng(0))
    run = Evolution(scene, Path("/nonexistent"), progress=False)
    run.records = results
    assert run.best() is results[0]   # the infeasible never win, however they were scored


def _evolve(out, *extra, quiet=True):
    return [sys.executable, "-m", "jellywarp", "evolve", str(SMALL), "--out", str(out),
            "--generations", "3", "--seed", "5"] + [a for t in TINY for a in ("--set", t)] + \
        (["--quiet"] if quiet else []) + list(extra)


def _final(out):
    with open(out / CHECKPOINT, "rb") as fh:
        state = pickle.load(fh)
    with h5py.File(out / "evolve.h5", "r") as f:
        records = {k: f["creatures"][k][:] for k in ("genome", "fitness", "distance")}
    return state["optimizer"].population, state["optimizer"].fitness, records, state["generation"]


def test_an_evolution_killed_and_resumed_ends_as_one_never_stopped(tmp_path):
    """kill -9 at a seeded moment after the first generation's checkpoint; --resume finishes it:
    the final population, its fitness and every record equal those of an uninterrupted run with
    the same seed (to the last bit)."""
    whole = tmp_path / "whole"
    assert subprocess.run(_evolve(whole), capture_output=True, cwd=tmp_path).returncode == 0
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_evolve(killed), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, cwd=tmp_path)
    delay = np.random.default_rng(11).uniform(0.0, 1.0)
    deadline = time.time() + 120
    try:
        while time.time() < deadline and not (killed / CHECKPOINT).exists():
            time.sleep(0.05)
        time.sleep(delay)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (killed / CHECKPOINT).exists()
    done_before = _final(killed)[3]
    assert done_before < 3, "the run ended before it was killed: nothing was tested"
    resumed = subprocess.run([sys.executable, "-m", "jellywarp", "evolve", "--resume",
                              str(killed), "--quiet"], capture_output=True, text=True,
                             cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    a, b = _final(whole), _final(killed)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    for key in a[2]:
        np.testing.assert_array_equal(a[2][key], b[2][key])
    assert a[3] == b[3] == 3


def test_cmaes_resumed_to_more_generations_ends_as_one_run_to_them(tmp_path):
    """CMA-ES run for one generation, then --resume --generations 3: the same records and
    population as a run of three (its random normals come from the pickled generator)."""
    whole, first = tmp_path / "whole", tmp_path / "first"
    for out, gens in ((whole, "3"), (first, "1")):
        done = subprocess.run(_evolve(out, "--optimizer", "cmaes", "--generations", gens),
                              capture_output=True, text=True, cwd=tmp_path)
        assert done.returncode == 0, done.stderr[-2000:]
    more = subprocess.run([sys.executable, "-m", "jellywarp", "evolve", "--resume", str(first),
                           "--generations", "3", "--quiet"], capture_output=True, text=True,
                          cwd=tmp_path)
    assert more.returncode == 0, more.stderr[-2000:]
    a, b = _final(whole), _final(first)
    for key in a[2]:
        np.testing.assert_array_equal(a[2][key], b[2][key])
    np.testing.assert_array_equal(a[0], b[0])
    refused = subprocess.run([sys.executable, "-m", "jellywarp", "evolve", "--resume",
                              str(first), "--population", "6", "--quiet"], capture_output=True,
                             text=True, cwd=tmp_path)
    assert refused.returncode == 2 and "--population" in refused.stderr


def test_best_toml_runs_and_reproduces_the_recorded_fitness_exactly(tmp_path, capsys):
    out = tmp_path / "evo"
    args = ["evolve", str(SMALL), "--out", str(out), "--generations", "1", "--quiet",
            "--optimizer", "cmaes"] + [a for t in TINY for a in ("--set", t)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "best creature" in printed and "fitness" in printed
    for name in ("evolve.h5", "best.toml", "fitness.png", "contours.png", "genes.png"):
        assert (out / name).stat().st_size > 0, name
    with h5py.File(out / "evolve.h5", "r") as f:
        recorded = f.attrs["best_raw_fitness"]
        assert f.attrs["optimizer"] == "cmaes" and len(f["creatures/fitness"]) == 9
        assert f["creatures/reason"].shape == (9,) and f["creatures/generation"][0] == -1
        assert f["creatures/fitness"][0] == pytest.approx(0.4 - 0.3 - 0.3)   # the initial one
    assert read_evolution(out / "evolve.h5")["initial_fitness"] == pytest.approx(0.4 - 0.3 - 0.3)
    with h5py.File(out / "evolve.h5", "r") as f:
        ranked = f.attrs["best_fitness"]
        initial = dict(f["initial"].attrs)
    assert main(["run", str(out / "best.toml"), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    assert "fitness normalised as" in capsys.readouterr().out
    with h5py.File(tmp_path / "run" / "run.h5", "r") as f:
        assert f.attrs["fitness"] == recorded
        # the fitness the evolution ranked it by, with what it divides by beside it
        assert f.attrs["fitness_normalised"] == ranked
        about = f["normalisation"].attrs
        assert "initial creature" in about["definition"] and about["cycles"] == 1
        assert about["evolution"] == str(out / "evolve.h5")
        w = about["weights"]
        for name in ("distance", "bending_energy", "energy_loss"):
            assert about[name] == initial[name]
        assert f.attrs["fitness_normalised"] == pytest.approx(
            w[0] * f.attrs["distance"] / abs(about["distance"])
            - w[1] * f.attrs["bending_energy"] / about["bending_energy"]
            - w[2] * f.attrs["energy_loss"] / about["energy_loss"], rel=1e-12)
    assert main(["report", "evolution", str(out)]) == 0
    assert (out / "evolution.png").stat().st_size > 0


@pytest.mark.parametrize("override, words", [
    ("evolve.population=1", ["evolve.population", ">= 2"]),
    ("evolve.optimizr=ga", ["evolve.optimizr", "allowed keys"]),
    ("evolve.timing=sometimes", ["evolve.timing", "t_cont, period, both, none"]),
    ("evolve.t_cont_range=[0.5, 0.6]", ["bell.t_cont = 0.39", "t_cont_range"]),
    ("evolve.controls=[5]", ["evolve.controls", "past the 2 points"]),
])
def test_a_bad_evolve_key_is_refused_before_any_work(tmp_path, capsys, override, words):
    out = tmp_path / "evo"
    assert main(["evolve", str(SMALL), "--out", str(out), "--set", override, "--quiet"]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert not out.exists()


def test_a_generation_on_a_local_ray_cluster_of_two_workers_is_the_local_one(tmp_path):
    """Each generation cut into two sub-batches run by two Ray workers: the same records."""
    pytest.importorskip("ray")
    local, cluster = tmp_path / "local", tmp_path / "cluster"
    for out, extra in ((local, []), (cluster, ["--cluster", "local:2"])):
        result = subprocess.run(_evolve(out, "--generations", "1", *extra), capture_output=True,
                                text=True, cwd=tmp_path)
        assert result.returncode == 0, result.stderr[-2000:]
    a, b = _final(local), _final(cluster)
    for key in a[2]:
        np.testing.assert_array_equal(a[2][key], b[2][key])
    np.testing.assert_array_equal(a[0], b[0])
