"""The bell swims (issue 3): bell scenes through run_scene, the coupling's invariants, the
eqs. 10-12 force, stiff and extreme cases, and what run.h5 holds."""

from pathlib import Path

import h5py
import numpy as np
import pytest
import warp as wp

from jellywarp.bell import BellKinematics
from jellywarp.body import MovingBody, circle
from jellywarp.fluid import FluidSimulation
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene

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


def test_a_struck_rigid_bell_shares_its_momentum_with_the_water():
    """V1 = m V0 / (m + m_a), with m_a = 2 T / V1^2 measured independently from the kinetic
    energy T of the projected water (the pressure impulse's work): within 5% (measured -3.8%
    at 50 x 50); the implicit solve's own added mass agrees with 2 T / V1^2 within 10%
    (measured +4.2%). The bell's added mass is some 13 times its own."""
    scene = load_scene(SMALL)
    sim = FluidSimulation(scene, "cpu")
    sim.dt = 0.01
    rest = BellKinematics(scene.bell).rest
    moving = MovingBody(sim, lambda t: rest, scene.bell.position, v0=0.01)
    record = moving.step()
    act = sim.active.numpy().astype(bool)
    u = sim.u_proj.numpy()[: sim.N][act]
    energy = 0.5 * sim.rho * (u**2).sum() * sim.h**2
    added = 2 * energy / record.body_v**2
    assert 5 < added / moving.mass < 20
    assert record.added_mass == pytest.approx(added, rel=0.1)
    assert record.body_v == pytest.approx(moving.mass * 0.01 / (moving.mass + added), rel=0.05)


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


@pytest.mark.parametrize("centre", [(0.1, 0.1), (0.1013, 0.1031)])   # on and off lattice symmetry
def test_the_paper_force_matches_a_numpy_transcription_and_archimedes(centre):
    """Eqs. 10-12 on the wall particles of a cylinder: the kernel equals a NumPy transcription
    (50 x 50); at 100 x 100 a hydrostatic pressure p = -rho g y pushes with rho g pi R^2 within
    15% (measured +9.7 to +9.9%; +19.5 to +20% at 50 x 50: the wall pressure is interpolated
    from the water side, an O(h) bias), as does the wall pressure force that drives the
    implicit update (+5.8 to +6.7%); a uniform pressure pushes with nothing."""
    sim = FluidSimulation(load_scene(SCENES / "still_water.toml"), "cpu")
    radius = 0.025
    moving = MovingBody(sim, lambda t: circle(radius, 64), centre)
    b = moving.body
    rng = np.random.default_rng(3)
    p = rng.normal(size=sim.N)
    u = rng.normal(scale=0.01, size=(sim.N + sim.G, 2))
    wall_v = rng.normal(scale=0.01, size=(len(b.wall_x), 2))
    fp, fv = moving.paper_force(p, wp.array(u, dtype=wp.vec2d, device=sim.device), wall_v)
    # NumPy transcription
    re, h, rho, c = sim.re_base, sim.h, sim.rho, moving.sound_speed
    x = sim.nodes()
    idx, cnt = b.stencil.numpy(), b.stencil_count.numpy()
    psi = b.psi.numpy()
    ref_p = ref_v = 0.0
    for k in range(len(b.wall_x)):
        js = idx[k, : cnt[k]]
        pk = psi[k, : cnt[k]] @ p[js]
        r = b.wall_x[k] - x[js]
        d = np.linalg.norm(r, axis=1)
        s = 2 * d / re
        dw = np.where(s < 1, -8 * d / re**2, 4 / re * (s - 2))
        grad = r * (dw / d)[:, None]
        scale = h * h * b.wall_ds[k] / (2 * re)
        ref_p -= scale * np.sum(grad[:, 1] * 0.5 * (p[js] - pk)) + pk * b.wall_n[k, 1] * b.wall_ds[k]
        mu = re * np.einsum("ij,ij->i", wall_v[k] - u[js], r) / (d**2 + 0.01 * re**2)
        pi = np.where(mu < 0, rho * (-c * mu + 2 * mu**2), 0.0)
        ref_v -= scale * np.sum(grad[:, 1] * pi)
    assert fp == pytest.approx(ref_p, rel=1e-10)
    assert fv == pytest.approx(ref_v, rel=1e-10)
    sim = FluidSimulation(load_scene(SCENES / "still_water.toml",
                                     ["domain.resolution=[100, 100]"]), "cpu")
    moving = MovingBody(sim, lambda t: circle(radius, 64), centre)
    b, x = moving.body, sim.nodes()
    wall_v = np.zeros((len(b.wall_x), 2))
    archimedes = sim.rho * 9.81 * np.pi * radius**2
    hydrostatic = -sim.rho * 9.81 * x[:, 1]
    zero = np.zeros_like(wall_v)
    assert moving.paper_force(hydrostatic, sim.u, zero)[0] == pytest.approx(archimedes, rel=0.15)
    assert b._wall_force(hydrostatic) == pytest.approx(archimedes, rel=0.15)
    assert abs(moving.paper_force(np.full(sim.N, 100.0), sim.u, zero)[0]) < 1e-9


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
