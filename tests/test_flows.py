"""The whole step against invariants and analytic solutions, at sizes CI affords.

Full-size figures (100 x 100) come from `jellywarp run` and `jellywarp report convergence`; see
README.md, "Validation".
"""

from pathlib import Path

import numpy as np
import pytest

import scipy.sparse as sp

from jellywarp.batch import Batch
from jellywarp.domain import NodeGrid
from jellywarp.fluid import FluidModel
from jellywarp.run import creature_of, run_scene
from jellywarp.scene import load_scene
from jellywarp.validation import ModeAmplitude, measure
from jellywarp.view import CreatureView

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def scene(name, *overrides):
    return load_scene(SCENES / f"{name}.toml", list(overrides))


def test_ghosts_mirror_walls_and_wrap_periodic_sides():
    grid = NodeGrid(4, 3, (0.0, 0.0), (1.0, 0.75), (True, False), {"top": (2.0, 0.0)})
    g = grid.ghosts(2)
    nodes = grid.node_positions()
    pos = g.mirror * nodes[g.src] + g.offset
    assert len(g.src) == (4 + 4) * (3 + 4) - 12
    # every ghost lies outside the box in y or is a periodic image in x
    outside = (pos[:, 1] < 0) | (pos[:, 1] > 0.75) | (pos[:, 0] < 0) | (pos[:, 0] > 1)
    assert outside.all()
    below = pos[:, 1] < 0
    np.testing.assert_allclose(pos[below, 1], -nodes[g.src[below], 1])
    above = pos[:, 1] > 0.75
    np.testing.assert_allclose(pos[above, 1], 1.5 - nodes[g.src[above], 1])
    np.testing.assert_allclose(g.shift[above], [[4.0, 0.0]] * above.sum())   # 2 U_lid
    assert (g.scale[below | above] == -1).all()
    side = ~(below | above)
    assert (g.scale[side] == 1).all()
    np.testing.assert_allclose(np.abs(pos[side, 0] - nodes[g.src[side], 0]), 1.0)


def test_pressure_matrix_is_the_laplacian_kernel(device):
    """The device-assembled eq. 9 in its fixed pattern, applied to a field, equals eq. 5 applied
    by its kernel (ghost values filled by the Neumann and periodic rules); its rows sum to zero;
    the border pins the level (row and column N: the constant c on every node)."""
    import warp as wp
    from jellywarp.kernels import fluid as K
    from jellywarp.kernels import operators as KO
    model = FluidModel(scene("poiseuille", "domain.resolution=[6, 12]"), device)
    pat, n = model.pattern, model.N
    full = sp.csr_matrix((pat.canonical, pat.columns, pat.row_start), shape=(n + 1, n + 1))
    lap = full[:n, :n]
    np.testing.assert_allclose(lap @ np.ones(n), 0.0, atol=1e-9 * abs(lap).max())
    np.testing.assert_allclose(full[:n, n].toarray().ravel(), pat.level)
    np.testing.assert_allclose(full[n, :n].toarray().ravel(), pat.level)
    assert pat.level == pytest.approx(np.abs(lap.diagonal()).mean())
    x = model.nodes
    phi = np.sin(3 * x[:, 0] * 2 * np.pi / 0.5) + x[:, 1] ** 3
    ext = wp.array(np.concatenate([phi, np.zeros(model.G)])[None], dtype=wp.float64,
                   device=device)
    running = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(K.ghost_scalars, (1, model.G), [ext, model.ghost_src, model.ghost_jump, n, running],
              device=device)
    vec = wp.array(np.stack([ext.numpy()[0], np.zeros(n + model.G)], axis=1)[None],
                   dtype=wp.vec2d, device=device)
    out = wp.zeros((1, n), dtype=wp.vec2d, device=device)
    no_cut = wp.zeros((0, 0, 0), dtype=wp.uint8, device=device)
    wp.launch(KO.laplacian, (1, n), [model.grid_struct(), no_cut, vec, out], device=device)
    np.testing.assert_allclose(lap @ phi, out.numpy()[0, :, 0], rtol=1e-10, atol=1e-8)


def test_still_water_stays_still(device, tmp_path):
    """Closed box at rest: max |u| below 1e-6 m/s after 1 s; no particle leaves the box."""
    sc = scene("still_water", "domain.resolution=[24, 24]")
    escaped = []

    def watch(sim, record):
        moved = sim.moved_particles()
        escaped.append(np.count_nonzero((moved < 0) | (moved > 0.2)))

    summary, sim = run_scene(sc, tmp_path, device=device, progress=False, on_step=watch)
    assert summary.error is None and sim.time == pytest.approx(1.0)
    assert np.abs(sim.velocity()).max() < 1e-6
    assert sum(escaped) == 0


def test_uniform_stream_stays_uniform(device):
    """Galilean check: a uniform stream through a periodic box, walls above and below moving
    with it, stays uniform (particles wrap, the remap reproduces constants, P stays flat)."""
    for remap in ("mls2", "shepard"):
        sc = scene("still_water", "domain.resolution=[20, 16]", "domain.size=[0.25, 0.2]",
                   "domain.periodic=[true, false]",
                   "initial.velocity=uniform", "initial.amplitude=0.05",
                   "domain.bottom_velocity=[0.05, 0.0]", "domain.top_velocity=[0.05, 0.0]",
                   "time.velocity_scale=0.05", "time.end=1.0", f"method.remap={remap}")
        summary, sim = run_scene(sc, None, device=device, progress=False)
        assert summary.error is None
        np.testing.assert_allclose(sim.velocity(), [[0.05, 0.0]] * sim.N, rtol=0, atol=1e-12)
        assert np.ptp(sim.pressure()) < 1e-9


def test_periodic_sides_carry_a_field_like_the_interior():
    """A transverse wave v = A sin(2 pi x) carried by u = 1 across a periodic side at CFL 0.7:
    the remap at the side columns is as accurate as inside (no hole in the periodic images)."""
    sc = scene("still_water", "domain.size=[1.0, 0.5]", "domain.resolution=[32, 16]",
               "domain.periodic=[true, true]", "initial.velocity=uniform", "initial.amplitude=1.0",
               "fluid.viscosity=0.0", "time.dt=0.021875", "time.end=1.0")
    batch = Batch(sc, [creature_of(sc)])
    x = batch.model.nodes
    u = np.stack([np.ones(batch.N), 0.01 * np.sin(2 * np.pi * x[:, 0])], axis=1)
    batch.state.u.assign(np.concatenate([u, np.zeros((batch.G, 2))])[None])
    batch.step()
    dt = batch.creatures[0].dt
    v = CreatureView(batch, 0).velocity()[:, 1]
    err = np.abs(v - 0.01 * np.sin(2 * np.pi * (x[:, 0] - dt)))
    column = np.arange(batch.N) % 32
    side = (column == 0) | (column == 31)
    assert err[side].max() < 2.0 * err[~side].max(), (err[side].max(), err[~side].max())


def test_taylor_green_decay_and_convergence():
    """Decay rate 8 pi^2 nu within 6% at 64 x 64 (measured 4.3%; 1.3% at 100 x 100, see README);
    L2 error falls at order 1.4 or better from 32 to 64 (measured 1.65); the paper's settings
    (Shepard remap, continuum lambda) decay far too fast."""
    results = {}
    for n in (32, 64):
        sc = scene("taylor_green", f"domain.resolution=[{n}, {n}]", "time.end=0.5")
        tracker = ModeAmplitude(sc)
        summary, sim = run_scene(sc, None, progress=False, on_step=tracker)
        results[n] = measure(sc, sim, tracker)
        assert summary.max_solver_residual < 1e-10
    assert abs(results[64]["decay_error"]) < 0.06
    order = np.log(results[32]["l2"] / results[64]["l2"]) / np.log(2)
    assert order > 1.4, results
    sc = scene("taylor_green", "domain.resolution=[48, 48]", "time.end=0.5",
               "method.remap=shepard", "method.laplacian_lambda=continuum")
    tracker = ModeAmplitude(sc)
    _, sim = run_scene(sc, None, progress=False, on_step=tracker)
    paper = measure(sc, sim, tracker)
    assert paper["decay_error"] > 1.0  # the Shepard remap's numerical viscosity


def test_reflection_gives_back_most_of_what_the_projection_takes():
    """Taylor-Green in the swimmer study's 20 cm box (nu = 1e-5, U = 0.05 m/s), 32 x 32 at CFL
    0.5: the numerical viscosity nu_eff - nu with method.projection = reflect is at most a
    quarter of the plain projection's (measured: 2.4e-6 against 1.5e-5 m^2/s; at 50 x 50 and
    finer, docs/validation.md); a uniform stream stays uniform to round-off with it."""
    extra = {}
    for projection in ("project", "reflect"):
        sc = scene("taylor_green", "domain.size=[0.2, 0.2]", "domain.resolution=[32, 32]",
                   "fluid.viscosity=1e-5", "fluid.density=1000", "initial.amplitude=0.05",
                   "time.end=4", f"method.projection={projection}")
        tracker = ModeAmplitude(sc)
        summary, sim = run_scene(sc, None, progress=False, on_step=tracker)
        assert summary.error is None and summary.max_solver_residual < 1e-10
        extra[projection] = measure(sc, sim, tracker)["nu_effective"] - 1e-5
    assert 0 < extra["reflect"] < 0.25 * extra["project"], extra
    stream = ("domain.resolution=[20, 16]", "domain.size=[0.25, 0.2]",
              "domain.periodic=[true, false]", "initial.velocity=uniform",
              "initial.amplitude=0.05", "domain.bottom_velocity=[0.05, 0.0]",
              "domain.top_velocity=[0.05, 0.0]", "time.velocity_scale=0.05", "time.end=0.5",
              "method.projection=reflect")
    # with the increment remap too, on what the particles carry
    for remap in ("mls2", "mls2_increment"):
        summary, sim = run_scene(scene("still_water", *stream, f"method.remap={remap}"), None,
                                 progress=False)
        np.testing.assert_allclose(sim.velocity(), [[0.05, 0.0]] * sim.N, rtol=0, atol=1e-12)


def test_projection_removes_more_divergence_as_resolution_grows():
    """MPS projection is approximate: after/before ratio of max |div| per step shrinks with h."""
    ratios = []
    for n in (16, 32, 64):
        sc = scene("taylor_green", f"domain.resolution=[{n}, {n}]", "time.end=0.1")
        steps = []
        run_scene(sc, None, progress=False,
                  on_step=lambda sim, r: steps.append(r.max_divergence / r.max_divergence_before))
        ratios.append(np.median(steps[1:]))
    assert ratios[0] > ratios[1] > ratios[2], ratios


def test_cavity_re100_matches_ghia():
    """32 x 32, Re = 100: every tabulated centreline point within 0.02 of Ghia et al."""
    sc = scene("cavity", "domain.resolution=[32, 32]", "time.end=20")
    summary, sim = run_scene(sc, None, progress=False)
    m = measure(sc, sim)
    assert summary.max_solver_residual < 1e-10
    assert m["max_dev"] < 0.02, m


def test_poiseuille_profile():
    """Steady body-force driven channel: within 2% (L2) of u = f y (H - y) / (2 nu)."""
    sc = scene("poiseuille", "domain.resolution=[10, 20]")
    summary, sim = run_scene(sc, None, progress=False)
    m = measure(sc, sim)
    assert m["l2"] < 0.02, m
    assert abs(m["nu_effective"] / sc.fluid.viscosity - 1) < 0.02


def test_inviscid_taylor_green_reports_an_effective_viscosity_not_a_relative_error():
    scene = load_scene(SCENES / "taylor_green.toml", ["fluid.viscosity=0.0",
                                                      "domain.resolution=[16,16]", "time.end=0.3"])
    tracker = ModeAmplitude(scene)
    summary, sim = run_scene(scene, None, progress=False, on_step=tracker)
    m = measure(scene, sim, tracker)
    assert m["decay_rate_exact"] == 0.0 and "decay_error" not in m
    # the decay is the method's own viscosity: nu_eff = rate / (kx^2 + ky^2), positive
    k2 = (2 * np.pi / scene.domain.size[0]) ** 2 + (2 * np.pi / scene.domain.size[1]) ** 2
    assert m["nu_effective"] == pytest.approx(m["decay_rate"] / k2) and m["nu_effective"] > 0
