"""A batch of creatures in one step: a creature in a batch does exactly what it does alone, a
stopped one is frozen while the others go on, the step's launches do not grow with the batch,
a step allocates nothing, and a fluid-only scene builds nothing of a bell."""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from jellywarp.batch import Batch
from jellywarp.cli import main
from jellywarp.records import COLUMN
from jellywarp.reports import stroke_variants
from jellywarp.run import creature_of, run_batch
from jellywarp.scene import load_scene, with_value
from jellywarp.view import CreatureView

ROOT = Path(__file__).resolve().parent.parent
SMALL = ROOT / "scenes" / "aurelia_small.toml"


def _creatures(count, end=0.2):
    """aurelia_small creatures whose strokes and contraction times differ (so their dt do)."""
    base = load_scene(SMALL, [f"time.end={end}"])
    scenes = stroke_variants(base, count)
    t_cont = (0.3, 0.39, 0.45)
    return [with_value(s, "bell.t_cont", t_cont[k % 3]) for k, s in enumerate(scenes)]


def _final(batch, b):
    view, body = CreatureView(batch, b), batch.bodies.body
    return dict(u=view.velocity(), p=view.pressure(), active=view.active_nodes(),
                y=body.y.numpy()[b], v=body.v.numpy()[b],
                steps=batch.state.step_count.numpy()[b], sums=batch.state.sums.numpy()[b])


def test_a_creature_in_a_batch_of_16_does_exactly_what_it_does_alone():
    """16 creatures of different strokes and time steps (so different step counts) in one
    batch: three of them run alone give the same records and final state, bit for bit (on the
    CPU: each creature's sums run in the same order, its hash grid queries visit only its own
    points in the same order, its solves are its own)."""
    scenes = _creatures(16)
    dts = {round(creature_of(s).dt, 12) for s in scenes}
    assert len(dts) > 1, "the creatures should differ in their time steps"
    summaries, batch = run_batch(scenes, progress=False)
    assert all(s.error is None for s in summaries)
    for b in (0, 7, 15):
        alone, single = run_batch([scenes[b]], progress=False)
        for key, value in _final(single, 0).items():
            np.testing.assert_array_equal(value, _final(batch, b)[key], err_msg=key)
        mine = summaries[b].swim
        for key in ("distance", "bending_energy", "energy_loss", "fitness", "min_added_mass"):
            assert alone[0].swim[key] == mine[key], key
        np.testing.assert_array_equal(alone[0].swim["distance_per_cycle"],
                                      mine["distance_per_cycle"])
        assert alone[0].max_solver_residual == summaries[b].max_solver_residual


def test_a_creature_that_fails_is_frozen_and_the_others_go_on(tmp_path):
    """The middle creature takes dt = 0.2 s without sub-steps and stops at its first step on the
    CFL check, named in its summary and its file: its failed step's record is not kept (nor
    counted in eq. 13), its last frame is the state that failed, and that state stays as it
    was while the others go on and end as they do alone."""
    base = load_scene(SMALL, ["time.end=0.3"])
    bad = with_value(with_value(base, "time.dt", 0.2), "bell.auto_substeps", False)
    scenes = [base, bad, with_value(base, "bell.t_cont", 0.3)]
    dirs = [tmp_path / str(k) for k in range(3)]
    failed = {}

    def watch(b, view, record):
        if b == 0 and record.step == 1:   # the step after the middle creature failed
            failed["u"] = CreatureView(view.batch, 1).velocity()
            failed["y"] = view.batch.bodies.body.y.numpy()[1]

    summaries, batch = run_batch(scenes, dirs, progress=False, on_step=watch)
    assert summaries[1].error.startswith("step 1, t = 0.2 s: CFL number")
    assert summaries[1].steps == 1 and summaries[1].swim is None
    assert summaries[0].error is None and summaries[2].error is None
    with h5py.File(dirs[1] / "run.h5", "r") as f:
        assert "CFL" in f.attrs["stopped"] and f["steps/time"].shape == (0,)
        assert f["frames/time"][-1] == pytest.approx(0.2)
        np.testing.assert_array_equal(f["frames/fluid/u"][-1], failed["u"])
    np.testing.assert_array_equal(CreatureView(batch, 1).velocity(), failed["u"])
    assert (batch.bodies.body.y.numpy()[1] == failed["y"]
            and batch.state.step_count.numpy()[1] == 1)
    for b in (0, 2):
        alone, single = run_batch([scenes[b]], progress=False)
        np.testing.assert_array_equal(CreatureView(single, 0).velocity(),
                                      CreatureView(batch, b).velocity())
        assert alone[0].swim["distance"] == summaries[b].swim["distance"]
        with h5py.File(dirs[b] / "run.h5", "r") as f:
            assert f.attrs["stopped"] == "" and f.attrs["distance"] == summaries[b].swim["distance"]


def test_the_grid_follows_each_body_its_own_way_as_it_would_alone():
    """Two cylinders struck up and down in one batch, the grid following each by whole rows:
    the rows move both ways (the water entering at rest), the place of each body in the world
    is its grid's shift plus its place in the grid, and each creature is bit for bit what it
    is alone."""
    from jellywarp import stroke as strokes
    from jellywarp.batch import Creature
    scene = load_scene(ROOT / "scenes" / "still_water.toml", ["domain.resolution=[40, 40]"])
    h = 0.2 / 40
    cylinder = strokes.rigid(strokes.circle(0.025, 64), 0.5 * h)
    bodies = [Creature(0.01, 12, cylinder, origin=(0.1, 0.1), v0=v, follow=True)
              for v in (0.5, -0.5)]
    batch = Batch(scene, bodies)
    for _ in range(12):
        batch.step()
    shift = batch.bodies.body.shift.numpy()
    assert shift[0] >= 2 * h and shift[1] <= -2 * h
    rows = batch.history_rows_of(0, 12)
    y = batch.bodies.body.y.numpy() + shift
    np.testing.assert_allclose(rows[:, -1, COLUMN["body_y"]], y, rtol=1e-12)
    for b in (0, 1):
        alone = Batch(scene, [bodies[b]])
        for _ in range(12):
            alone.step()
        mine, single = CreatureView(batch, b), CreatureView(alone, 0)
        np.testing.assert_array_equal(single.velocity(), mine.velocity())
        np.testing.assert_array_equal(single.active_nodes(), mine.active_nodes())
        np.testing.assert_array_equal(alone.history_rows_of(0, 12)[0], rows[b])


def test_kernel_launches_per_step_do_not_grow_with_the_batch():
    bell = []
    for count in (1, 3, 8):
        batch = Batch(_creatures(count)[0], [creature_of(s) for s in _creatures(count)])
        batch.step()
        bell.append(batch.launches)
    fluid_scene = load_scene(ROOT / "scenes" / "cavity.toml", ["domain.resolution=[12, 12]"])
    fluid = []
    for count in (1, 4):
        batch = Batch(fluid_scene, [creature_of(fluid_scene)] * count)
        batch.step()
        fluid.append(batch.launches)
    assert len(set(bell)) == 1 and len(set(fluid)) == 1
    assert fluid[0] < bell[0]


def test_a_bell_factors_each_step_once_and_a_fluid_grid_once_per_run():
    """One symbolic analysis per run; a bell's first step's matrix is factored once (per
    creature), and each later step's once; a fluid-only grid is factored at set-up only."""
    scenes = _creatures(2)
    batch = Batch(scenes[0], [creature_of(s) for s in scenes])
    assert batch.solver.factorizations == 0
    batch.step()
    assert batch.solver.factorizations == 2
    batch.step()
    assert batch.solver.factorizations == 4
    fluid_scene = load_scene(ROOT / "scenes" / "cavity.toml", ["domain.resolution=[12, 12]"])
    fluid = Batch(fluid_scene, [creature_of(fluid_scene)] * 2)
    for _ in range(5):
        fluid.step()
    assert fluid.solver.factorizations == 1


def test_a_step_allocates_nothing():
    """Warp's allocation tracker (device arrays and the hash grid's own buffers) sees no
    allocation in a step of a bell batch or of a fluid batch."""
    fluid_scene = load_scene(ROOT / "scenes" / "cavity.toml", ["domain.resolution=[12, 12]"])
    scenes = _creatures(2)
    for batch in (Batch(scenes[0], [creature_of(s) for s in scenes]),
                  Batch(fluid_scene, [creature_of(fluid_scene)])):
        batch.step()
        report = []
        with wp.ScopedMemoryTracker("step", print=False, report_func=report.append) as tracker:
            tracker.clear()
            batch.step()
            batch.step()
            tracker.report()
        totals = report[0].split("Total allocations:")[1].split("Peak usage:")[0]
        assert totals.strip() == "", report[0]


def _arrays(batch):
    """Every device array of a batch by name: its own, its state's, its work arrays', its
    bodies' (and their structs Body, Wall, Stroke), its model's and its solver's. Not walked,
    as they only hold references to arrays walked here: state.body (the bodies' state arrays by
    checkpoint name) and the structs gathered for launches (batch.grid, batch.counters,
    bodies.presence, bodies.presence_next)."""
    from jellywarp.kernels import bell as KB
    found = {}
    sources = [("", vars(batch)), ("state.", vars(batch.state)), ("work.", vars(batch.work)),
               ("bodies.", vars(batch.bodies)), ("model.", vars(batch.model)),
               ("solver.", vars(batch.solver))]
    for name, cls in (("body", KB.Body), ("wall", KB.Wall), ("stroke", KB.Stroke)):
        struct = getattr(batch.bodies, name, None)
        if struct is not None:
            sources.append((f"bodies.{name}.", {k: getattr(struct, k) for k in cls.vars}))
    for prefix, items in sources:
        for key, value in items.items():
            if isinstance(value, wp.array) and value.size:
                found[prefix + key] = value
    return found


def _aliases(batch):
    """The names meant to hold (part of) another name's memory, and whose: eq. 9's right sides
    and solutions of P_a and P_b (slices of work.rhs and work.sol along k), the flat views the
    hash grid reads, the pressure's body velocity (the body's own), the residual every solve
    returns (the solver's), a body's eq. 9 values (the bodies'), and the values the solver
    last factored (the batch's)."""
    out = {"work.rhs_a": "work.rhs", "work.rhs_b": "work.rhs",
           "work.sol_a": "work.sol", "work.sol_b": "work.sol",
           "bodies.v_pressure": "bodies.body.v_pressure",
           "residual": "solver.residual", "solver._device_values": "values"}
    for name in ("x_moved", "u_moved", "moved_points"):
        out[f"work.{name}_flat"] = f"work.{name}"
    out["values"] = "bodies.values"   # the batch's eq. 9 values are its bodies' (or the water's)
    return out


@pytest.mark.parametrize("kind", ["bell", "fluid"])
def test_no_buffer_exists_twice(kind):
    """No two names hold the same memory, but the expected aliases (``_aliases``), each of which
    lies inside the memory of the name it stands for."""
    if kind == "bell":
        scenes = _creatures(2)
        batch = Batch(scenes[0], [creature_of(s) for s in scenes])
    else:
        scene = load_scene(ROOT / "scenes" / "cavity.toml", ["domain.resolution=[12, 12]"])
        batch = Batch(scene, [creature_of(scene)])
    batch.step()   # the solver holds what it factored
    arrays, aliases = _arrays(batch), _aliases(batch)
    owners = {}
    for name, array in arrays.items():
        if name in aliases:
            owner = arrays[aliases[name]]
            assert owner.ptr <= array.ptr < owner.ptr + owner.capacity, (name, aliases[name])
            continue
        owners.setdefault(array.ptr, []).append(name)
    shared = [names for names in owners.values() if len(names) > 1]
    assert not shared, shared
    body = ("bodies.", "bodies.body.", "bodies.wall.", "bodies.stroke.") if kind == "bell" else ()
    for prefix in ("state.", "work.", "model.", "solver.") + body:   # the walk reached them all
        assert any(name.startswith(prefix) for name in arrays), prefix


def test_a_fluid_scene_builds_and_compiles_nothing_of_a_bell(tmp_path):
    code = f"""
import warp as wp
wp.config.log_level = wp.LOG_WARNING
from jellywarp.run import run_scene
from jellywarp.scene import load_scene
from jellywarp.kernels import bell as KB, remap as KR
summary, view = run_scene(load_scene({str(ROOT / 'scenes' / 'cavity.toml')!r},
                          ["domain.resolution=[10, 10]", "time.end=0.2"]), None, progress=False)
b = view.batch
body = b.bodies
assert not view.has_body and body.values.shape == (1, b.model.pattern.nnz)
assert (body.values.numpy()[0] == b.model.pattern.canonical).all()   # the uncut matrix, shared
for presence in (body.presence, body.presence_next):
    assert presence.cut.size == 0 and presence.active.size == 0 and presence.distance.size == 0
for name in ("body", "stroke", "wall"):
    assert not hasattr(b, name) and not hasattr(body, name), name
assert body.samples == 0 and b.work.samples == b.N + b.G
assert KR.remap_mls2.module.execs, "the fluid module was not loaded"
assert not KB.classify_nodes.module.execs, "the bell module was compiled"
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr


def test_the_batched_step_runs_on_each_device(device):
    """A bell batch of two and a fluid batch step on the device without a fault; on CUDA they
    agree with the CPU to 1e-9 of their scale after four steps (float64 throughout, only
    summation orders differ). On the CPU alone this only runs the step."""
    scenes = _creatures(2)
    fluid_scene = load_scene(ROOT / "scenes" / "cavity.toml", ["domain.resolution=[12, 12]"])
    results = {}
    for dev in {"cpu", device}:
        bell = Batch(scenes[0], [creature_of(s) for s in scenes], dev)
        fluid = Batch(fluid_scene, [creature_of(fluid_scene)], dev)
        for _ in range(4):
            bell.step()
            fluid.step()
        assert (bell.state.status.numpy() == 0).all() and (fluid.state.status.numpy() == 0).all()
        results[dev] = (CreatureView(bell, 1).velocity(), bell.bodies.body.y.numpy().copy(),
                        CreatureView(fluid, 0).velocity())
    for a, b in zip(results["cpu"], results[device]):
        assert np.isfinite(b).all()
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * np.abs(a).max())


def test_sweep_runs_the_product_as_one_batch_and_writes_a_table_and_a_plot(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", str(SMALL), "bell.t_cont=0.3,0.39", "fitness.w_v=0.4,1.0",
                 "--set", "time.end=0.1", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "4 creature(s) in one batch" in printed and "fitness" in printed
    rows = list(__import__("csv").DictReader(open(out / "sweep.csv")))
    assert [(r["bell.t_cont"], r["fitness.w_v"]) for r in rows] == [
        ("0.3", "0.4"), ("0.3", "1.0"), ("0.39", "0.4"), ("0.39", "1.0")]
    assert all(r["status"] == "done" for r in rows)
    for r in rows:
        with h5py.File(Path(r["dir"]) / "run.h5", "r") as f:
            assert f.attrs["fitness"] == pytest.approx(float(r["fitness"]))
            assert f"t_cont = {r['bell.t_cont']}" in f.attrs["scene"]
    # the weights change the fitness, not the swimming
    assert rows[0]["distance"] == rows[1]["distance"]
    assert float(rows[1]["fitness"]) > float(rows[0]["fitness"])
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("axis, words", [
    ("bell.t_conts=0.3,0.4", ["bell.t_conts", "allowed keys"]),
    ("bell.t_cont=0.3,-1", ["bell.t_cont", "> 0.0"]),
    ("fluid.viscosity=1e-6,2e-6", ["fluid.viscosity differs", "share"]),
    ("t_cont=0.3", ["section.key"]),
])
def test_sweep_refuses_a_bad_axis_before_any_work(tmp_path, capsys, axis, words):
    out = tmp_path / "sweep"
    assert main(["sweep", str(SMALL), axis, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert not out.exists()
