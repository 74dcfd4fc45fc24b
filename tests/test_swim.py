"""The bell swims (issue 3): bell scenes through run_scene, the coupling's invariants, the
eqs. 10-12 force, stiff and extreme cases, and what run.h5 holds."""

from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.bell import BellKinematics
from jellywarp.kernels import bell_coupling as KC
from jellywarp.kernels import layout as L
from jellywarp.records import COLUMN
from jellywarp.reports import coupling_cases
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene
from jellywarp.view import CreatureView

SCENES = Path(__file__).resolve().parent.parent / "scenes"
SMALL = SCENES / "aurelia_small.toml"
RIGID = "bell.contracted_controls=[[0.05, 0.0], [-0.05, 0.0]]"   # d_i = q_i: no stroke


def _run(*overrides, out=None):
    summary, sim = run_scene(load_scene(SMALL, list(overrides)), out, progress=False)
    return summary, sim


def test_a_bell_that_never_deforms_stays_and_leaves_still_water_still():
    summary, sim = _run(RIGID, "time.end=1.0")
    assert summary.error is None and summary.simulated_time == pytest.approx(1.0)
    assert abs(summary.swim["distance"]) < 1e-6
    assert np.abs(sim.velocity()).max() < 1e-6


def test_a_reflecting_bell_records_the_velocity_it_moved_at(tmp_path):
    """method.projection = reflect: the bell keeps 2 V - V_n at odd steps, but run.h5's body_v
    is the velocity it moved at, dy/dt of body_y to round-off, at every step; it swims the
    first cycle within 10% of the plain projection's (measured 1.95 against 2.05 mm at 50 x
    50)."""
    distance = {}
    for projection in ("project", "reflect"):
        summary, _ = _run("time.end=1.0", f"method.projection={projection}",
                          out=tmp_path / projection)
        assert summary.error is None
        distance[projection] = summary.swim["distance"]
    with h5py.File(tmp_path / "reflect" / "run.h5", "r") as f:
        t, y, v = f["steps/time"][:], f["steps/body_y"][:], f["steps/body_v"][:]
    np.testing.assert_allclose(np.diff(y) / np.diff(t), v[1:], rtol=0, atol=1e-12)
    assert distance["reflect"] == pytest.approx(distance["project"], rel=0.1)


def test_a_struck_rigid_bell_shares_its_momentum_with_the_water(device):
    """V1 = m V0 / (m + m_a), with m_a = 2 T / V1^2 measured independently from the kinetic
    energy T of the projected water (the pressure impulse's work): within 5% (measured -3.8%
    at 50 x 50); the implicit solve's own added mass agrees with 2 T / V1^2 within 10%
    (measured +4.2%). The bell's added mass is some 12 times its own (11.2 kg/m)."""
    scene = load_scene(SMALL)
    rest = BellKinematics(scene.bell).rest
    h = 0.2 / 50
    bell = Creature(0.01, 1, strokes.rigid(rest, 0.5 * h), origin=scene.bell.position, v0=0.01)
    batch = Batch(scene, [bell], device)
    batch.step()
    v1 = batch.history_rows_of(0, 1)[0, 0, COLUMN["body_v"]]
    act = CreatureView(batch, 0).active_nodes()
    u = batch.work.u_proj.numpy()[0, : batch.N][act]
    energy = 0.5 * 1000.0 * (u**2).sum() * h**2
    added = 2 * energy / v1**2
    mass = float(batch.bodies.body.mass.numpy()[0])
    assert 5 < added / mass < 20
    assert batch.bodies.body.added_mass.numpy()[0] == pytest.approx(added, rel=0.1)
    assert v1 == pytest.approx(mass * 0.01 / (mass + added), rel=0.05)


@pytest.mark.parametrize("steps,reflected", [(20, 0), (10, 1)])   # none, and some
def test_no_particle_ends_inside_the_bell_at_cfl_about_one(steps, reflected):
    """One step per paper step: at 20 per cycle the wall moves up to 0.89 spacings a step and no
    particle even reaches it (the water by the wall moves with it); at 10 per cycle (1.8
    spacings; time.max_cfl raised to 2) particles cross into the bell and are reflected (4 of
    them), and none ends a step inside it."""
    scene = load_scene(SMALL, ["bell.auto_substeps=false", "time.end=1.0", "time.max_cfl=2",
                               f"bell.steps_per_cycle={steps}"])
    summary, sim = run_scene(scene, None, progress=False)
    assert summary.error is None
    assert summary.swim["wall_cfl"] == pytest.approx(17.88 / steps, rel=0.01)
    assert summary.swim["particles_inside"] == 0
    if reflected:
        assert summary.swim["particles_reflected"] >= reflected
    else:
        assert summary.swim["particles_reflected"] == 0


def _placed_cylinder(n, centre, device, radius=0.025, sets=()):
    """A rigid cylinder in still water, n x n nodes, its wall stencils placed."""
    scene = load_scene(SCENES / "still_water.toml", [f"domain.resolution=[{n}, {n}]", *sets])
    body = Creature(1.0, 1, strokes.rigid(strokes.circle(radius, 64), 0.5 * 0.2 / n),
                    origin=centre)
    batch = Batch(scene, [body], device)
    batch.advance_to("placement")
    return batch


def _paper_force(batch, p, u):
    """y components of the eqs. 10-12 pressure and viscous forces for node pressures p (N,)
    and node velocities u (N + G, 2), the body's pressure taken at V = 0."""
    dev, m = batch.device, batch.model
    ext = np.concatenate([p, np.zeros(batch.G + 1)])
    pressure = wp.array(ext[None], dtype=wp.float64, device=dev)
    batch.work.acc.zero_()
    wp.launch(KC.wall_pressure_force, (1, batch.bodies.mw),
              [batch.bodies.wall, pressure, pressure, batch.bodies.stroke,
               batch.state.step_count, batch.bodies.body, batch.bodies.params,
               batch.state.status, batch.work.acc],
              device=dev)
    force_wall = float(batch.work.acc.numpy()[0, L.ACC_FORCE_A])
    wp.launch(KC.paper_wall_force, (1, batch.bodies.mw),
              [batch.bodies.wall, m.x, wp.array(u[None], dtype=wp.vec2d, device=dev), pressure,
               batch.bodies.stroke, batch.bodies.body, batch.bodies.params, batch.counters,
               batch.work.acc], device=dev)
    acc = batch.work.acc.numpy()[0]
    return acc[L.ACC_PAPER_PRESSURE], acc[L.ACC_PAPER_VISCOUS], force_wall


@pytest.mark.parametrize("centre", [(0.1, 0.1), (0.1013, 0.1031)])   # on and off lattice symmetry
def test_the_paper_force_matches_a_numpy_transcription_and_archimedes(centre, device):
    """Eqs. 10-12 on the wall particles of a cylinder: the kernel equals a NumPy transcription
    (50 x 50); at 100 x 100 a hydrostatic pressure p = -rho g y pushes with rho g pi R^2 within
    15% (measured +9.7 to +9.9%; +19.5 to +20% at 50 x 50: the wall pressure is interpolated
    from the water side, an O(h) bias), as does the wall pressure force that drives the
    implicit update (+5.8 to +6.7%); a uniform pressure pushes with nothing."""
    radius = 0.025
    batch = _placed_cylinder(50, centre, device, radius)
    table, m = batch.bodies.tables[0], batch.model
    mw = table.wall_count[0]
    rng = np.random.default_rng(3)
    p = rng.normal(size=batch.N)
    u = rng.normal(scale=0.01, size=(batch.N + batch.G, 2))
    wall_v = np.zeros(table.wall_v.shape)
    wall_v[0, :mw] = rng.normal(scale=0.01, size=(mw, 2))
    batch.bodies.stroke.wall_v = wp.array(wall_v[None], dtype=wp.vec2d, device=batch.device)
    fp, fv, _ = _paper_force(batch, p, u)
    # NumPy transcription
    re, h, rho, c = m.re_base, m.h, m.rho, 1.0
    x = m.nodes
    idx, cnt = batch.bodies.wall.index.numpy()[0], batch.bodies.wall.count.numpy()[0]
    psi = batch.bodies.wall.psi.numpy()[0]
    ref_p = ref_v = 0.0
    for k in range(mw):
        js = idx[k, : cnt[k]]
        pk = psi[k, : cnt[k]] @ p[js]
        xk, nk, ds = table.wall_x[0, k] + centre, table.wall_n[0, k], table.wall_ds[0, k]
        r = xk - x[js]
        d = np.linalg.norm(r, axis=1)
        s = 2 * d / re
        dw = np.where(s < 1, -8 * d / re**2, 4 / re * (s - 2))
        grad = r * (dw / d)[:, None]
        scale = h * h * ds / (2 * re)
        ref_p -= scale * np.sum(grad[:, 1] * 0.5 * (p[js] - pk)) + pk * nk[1] * ds
        mu = re * np.einsum("ij,ij->i", wall_v[0, k] - u[js], r) / (d**2 + 0.01 * re**2)
        pi = np.where(mu < 0, rho * (-c * mu + 2 * mu**2), 0.0)
        ref_v -= scale * np.sum(grad[:, 1] * pi)
    assert fp == pytest.approx(ref_p, rel=1e-10)
    assert fv == pytest.approx(ref_v, rel=1e-10)
    batch = _placed_cylinder(100, centre, device, radius)
    archimedes = 1000.0 * 9.81 * np.pi * radius**2
    hydrostatic = -1000.0 * 9.81 * batch.model.nodes[:, 1]
    still = np.zeros((batch.N + batch.G, 2))
    fp, _, force_wall = _paper_force(batch, hydrostatic, still)
    assert fp == pytest.approx(archimedes, rel=0.15)
    assert force_wall == pytest.approx(archimedes, rel=0.15)
    assert abs(_paper_force(batch, np.full(batch.N, 100.0), still)[0]) < 1e-9


@pytest.mark.parametrize("n", [50, 100])
def test_linear_wall_weights_push_with_archimedes(n, device):
    """method.wall_interpolation = linear: the wall elements' moving-least-squares weights are
    exact for a linear pressure, so a hydrostatic one pushes the cylinder with rho g pi R^2 to
    the polygon's error (measured -0.16% at 50 x 50, +0.19% and -0.16% at 100 x 100 on and
    off the lattice's symmetry; the Shepard weights: +12.9% and +6.7%), and a uniform one with
    nothing; the flux keeps the Shepard weights."""
    radius = 0.025
    archimedes = 1000.0 * 9.81 * np.pi * radius**2
    for centre in ((0.1, 0.1), (0.1013, 0.1031)):
        batch = _placed_cylinder(n, centre, device, radius, ["method.wall_interpolation=linear"])
        hydrostatic = -1000.0 * 9.81 * batch.model.nodes[:, 1]
        still = np.zeros((batch.N + batch.G, 2))
        force_wall = _paper_force(batch, hydrostatic, still)[2]
        assert force_wall == pytest.approx(archimedes, rel=0.005)
        assert abs(_paper_force(batch, np.full(batch.N, 100.0), still)[2]) < 1e-9
        count = batch.bodies.wall.count.numpy()[0]
        psi = batch.bodies.wall.psi.numpy()[0]
        used = count > 0
        np.testing.assert_allclose([psi[e, :count[e]].sum() for e in np.flatnonzero(used)], 1.0)
        assert (psi >= 0).all()   # the flux's weights stay Shepard's


@pytest.mark.parametrize("centre", ["[0.1,0.1]", "[0.1013,0.1031]"])   # on and off symmetry
def test_neumann_wall_pressure_pushes_with_archimedes(centre, device):
    """method.wall_interpolation = neumann: the Shepard average carried to the wall by
    dP/dn = rho (f - dW/dt).n makes a held cylinder in a resting column under gravity feel
    rho g A (10 per D, 40 x 40 nodes, 50 steps): measured 4e-16 and +0.060% on and off the
    lattice's symmetry, where the Shepard average alone gives +12.0% and +11.5% (the band 0.01
    spacings; with 0.3 +15.3% and +16.0%, neumann 0 and -0.22%); the water stays at rest."""
    for band, shepard_error in ((0.01, 0.11), (0.3, 0.15)):
        sets = [f"body.position={centre}", f"method.inactive_band={band}"]
        row = coupling_cases.archimedes(SCENES, 10, device, [*sets,
                                                             "method.wall_interpolation=neumann"])
        assert abs(row["error"]) < 0.005
        assert row["max_speed"] < 1e-10
        row = coupling_cases.archimedes(SCENES, 10, device, sets)
        assert row["error"] > shepard_error


@pytest.mark.parametrize("case,overrides,substeps", [
    ("contraction in 0.05 s", ["bell.t_cont=0.05", "time.end=0.1"], 10),
    ("one spacing thick", ["bell.thickness=0.004", "time.end=0.5"], 2),
    ("near the bottom wall", ["bell.position=[0.1, 0.02]", "bell.follow=false",
                              "time.end=0.5"], 2),
    ("dt 0.2 s, 10x the wall CFL", ["time.dt=0.2", "time.end=0.4"], 8),
])
def test_stiff_cases_run_stably_by_sub_steps(case, overrides, substeps):
    summary, sim = _run(*overrides)
    assert summary.error is None, case
    assert summary.swim["substeps"] == substeps
    assert summary.swim["particles_inside"] == 0
    assert np.isfinite(sim.velocity()).all() and summary.swim["distance"] > 0


def test_dt_past_the_cfl_limit_without_sub_steps_stops_and_says_why():
    summary, _ = _run("time.dt=0.2", "bell.auto_substeps=false", "time.end=0.4")
    assert summary.error and "CFL number" in summary.error and "time.max_cfl" in summary.error


def test_a_stroke_that_folds_the_contour_is_refused():
    with pytest.raises(SceneError, match="folds the contour"):
        load_scene(SMALL, ["bell.contracted_controls=[[-0.03, 0.01], [0.03, 0.01]]"])


def test_a_bell_run_writes_its_outputs(tmp_path):
    summary, _ = _run("time.end=1.0", out=tmp_path)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        frames = f["frames/time"].shape[0]
        assert f["frames/bell/contour"].shape == (frames, 40, 2)
        steps = f["steps/time"].shape[0]
        for name in ("body_y", "body_v", "bending_energy", "energy_loss", "added_mass",
                     "force_paper_pressure", "inside"):
            assert f[f"steps/{name}"].shape == (steps,)
        assert f["steps/inside"][:].sum() == 0
        d, eb, el = (f.attrs[k] for k in ("distance", "bending_energy", "energy_loss"))
        assert d == pytest.approx(f["steps/body_y"][-1]) and d > 0
        assert f.attrs["mean_speed"] == pytest.approx(d / 1.0)
        assert f.attrs["fitness"] == pytest.approx(0.4 * d - 0.3 * eb - 0.3 * el)
        assert el == pytest.approx(f["steps/energy_loss"][:].mean())
        # the bell's contour in the last frame is where the bell is
        rest = BellKinematics(load_scene(SMALL).bell).rest + (0.1, 0.06)
        np.testing.assert_allclose(f["frames/bell/contour"][-1], rest + (0, d), atol=1e-9)
    from jellywarp.cli import main
    assert main(["plot", str(tmp_path / "run.h5")]) == 0
    assert (tmp_path / "bell_velocity.png").stat().st_size > 10_000
    assert (tmp_path / "vorticity.png").stat().st_size > 10_000
