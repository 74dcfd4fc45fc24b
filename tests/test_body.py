"""The immersed body's implicit coupling (sec. 4): the added mass of a rigid cylinder."""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

from jellywarp.body import ImmersedBody, circle, confinement_factor
from jellywarp.fluid import FluidSimulation
from jellywarp.kernels import fluid as K
from jellywarp.scene import load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"
R, BOX = 0.025, 0.2


def _cylinder(n, device="cpu"):
    sim = FluidSimulation(load_scene(SCENES / "still_water.toml", [f"domain.resolution=[{n},{n}]"]),
                          device)
    body = ImmersedBody(sim, circle(R, 64), (0.1, 0.1))
    sim.u_star.zero_()
    wp.launch(K.ghost_vectors, sim.G, [sim.u_star, sim.ghost_src, sim.ghost_scale,
                                       sim.ghost_shift, sim.N], device=sim.device)
    return sim, body


def test_cylinder_added_mass_in_a_box(device):
    """rho pi R^2 times the box's confinement factor (that of a circular container of the same
    area, 1.103; the inscribed and circumscribed circles bound it to 1.065-1.133), within 15%
    (measured +2.1% at 50 x 50, +1.1% at 100 x 100); the struck cylinder then shares its momentum,
    V1 = m V0 / (m + m_a), within 5%."""
    sim, body = _cylinder(50, device)
    v0, dt = 0.01, 1e-3
    zero = np.zeros((len(body.wall_x), 2))
    v1, p, added, residual = body.implicit_pressure(sim.u_star, zero, v0, dt)
    free = sim.rho * np.pi * R**2
    expected = free * confinement_factor(R, BOX)
    assert residual < 1e-10
    assert added == pytest.approx(expected, rel=0.15)
    b_in, b_out = BOX / 2, BOX / np.sqrt(2)
    assert (b_out**2 + R**2) / (b_out**2 - R**2) * 0.95 < added / free
    assert added / free < (b_in**2 + R**2) / (b_in**2 - R**2) * 1.05
    assert v1 == pytest.approx(body.mass * v0 / (body.mass + expected), rel=0.05)
    # at rest in still water nothing moves
    v_rest, p_rest, _, _ = body.implicit_pressure(sim.u_star, zero, 0.0, dt)
    assert v_rest == 0.0 and np.abs(p_rest).max() == 0.0


def test_body_nodes_and_pairs():
    """Nodes under or within 0.3 h of the cylinder are inactive; no neighbour pair of an active
    node reaches an inactive one."""
    sim, body = _cylinder(50)
    x = sim.nodes()
    r = np.linalg.norm(x - 0.1, axis=1)
    act = sim.active_nodes()
    assert not act[r < R].any() and act[r > R + 0.3 * sim.h + 1e-4].all()
    nbr, count = sim.nbr.numpy(), sim.count.numpy()
    for i in np.nonzero(act)[0]:
        js = nbr[i, : count[i]]
        assert act[js[js < sim.N]].all()
    assert (count[~act] == 0).all()


def test_struck_cylinder_coasts_and_no_particle_enters_it():
    """A cylinder struck to 1 cm/s in still water: the first step shares its momentum with the
    added mass, then it coasts, slowing as the box's far wall nears, with step-to-step changes
    below 4% of its speed (measured at most 3.1%, early on; nodes switching on and off under
    its edge make it jitter); no
    moved particle ends a step inside it."""
    from jellywarp.body import MovingBody
    sim = FluidSimulation(load_scene(SCENES / "still_water.toml", ["domain.resolution=[40, 40]"]),
                          "cpu")
    sim.dt = 0.1
    c = circle(R, 64)
    moving = MovingBody(sim, lambda t: c, (0.1, 0.1), v0=0.01)
    records = [moving.step() for _ in range(20)]
    v = np.array([r.body_v for r in records])
    expected_v1 = moving.mass * 0.01 / (moving.mass + sim.rho * np.pi * R**2
                                         * confinement_factor(R, BOX))
    assert v[0] == pytest.approx(expected_v1, rel=0.05)
    assert np.abs(np.diff(v[1:])).max() < 0.04 * v[0]
    assert 0.8 * v[0] < v[-1] < v[0]
    assert sum(r.inside for r in records) == 0
    assert records[-1].body_y == pytest.approx(v.sum() * sim.dt, rel=1e-12)


def test_a_body_at_rest_in_still_water_stays_and_leaves_the_water_still():
    from jellywarp.body import MovingBody
    sim = FluidSimulation(load_scene(SCENES / "still_water.toml", ["domain.resolution=[40, 40]"]),
                          "cpu")
    sim.dt = 0.1
    c = circle(R, 64)
    moving = MovingBody(sim, lambda t: c, (0.1, 0.1))
    for _ in range(10):
        r = moving.step()
    assert abs(r.body_y) < 1e-6 and np.abs(sim.velocity()).max() < 1e-6


def test_recentre_moves_the_grid_by_whole_rows_and_keeps_the_water_in_place():
    from jellywarp.body import MovingBody
    sim = FluidSimulation(load_scene(SCENES / "still_water.toml", ["domain.resolution=[40, 40]"]),
                          "cpu")
    c = circle(R, 64)
    moving = MovingBody(sim, lambda t: c, (0.1, 0.1), follow=True)
    x = sim.nodes()
    field = np.stack([np.sin(40 * x[:, 1]), x[:, 0] * x[:, 1]], axis=1)
    sim.u.assign(np.concatenate([field, np.zeros((sim.G, 2))]))
    pressure = x[:, 0] + 10 * x[:, 1]
    sim.p.assign(np.concatenate([pressure, np.zeros(sim.G)]))
    active = sim.active_nodes().copy()
    h = sim.grid.spacing[1]
    moving.y = 2.5 * h
    assert moving.recentre() == 2
    assert moving.y == pytest.approx(0.5 * h) and moving.domain_shift == pytest.approx(2 * h)
    u = sim.velocity().reshape(40, 40, 2)
    np.testing.assert_array_equal(u[:38], field.reshape(40, 40, 2)[2:])
    assert np.all(u[38:] == 0)
    # the pressure and the bell's inactive nodes move with the water (frames stay consistent)
    np.testing.assert_array_equal(sim.pressure().reshape(40, 40)[:38], pressure.reshape(40, 40)[2:])
    flags = sim.active_nodes().reshape(40, 40)
    np.testing.assert_array_equal(flags[:38], active.reshape(40, 40)[2:])
    assert flags[38:].all() and not active.all()
