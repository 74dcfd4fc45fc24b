"""Closed-box hydrostatics (issue 18, item 3): the walls' ghost pressure carries dP/dn =
rho f.n, solved in eq. 9 itself. Still water under gravity stays still to round-off and its
pressure is the linear hydrostatic one; a flow under gravity moves as the one without it, its
pressure differing by rho f.x + const; so does the water around a body held at rest."""

from pathlib import Path

import numpy as np
import pytest

from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.numerics import time_step
from jellywarp.records import COLUMN
from jellywarp.scene import SceneError, load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"
G = -9.81


def _batch(name, overrides, device, steps, dt=None, stroke=None):
    scene = load_scene(SCENES / f"{name}.toml", overrides)
    dt = dt or time_step(scene)
    creature = Creature(dt, steps) if stroke is None else \
        Creature(dt, steps, stroke(scene), origin=(0.1, 0.1))
    return scene, Batch(scene, [creature], device)


def _run(batch, steps):
    for _ in range(steps):
        batch.step()
    assert batch.state.status.numpy()[0] != 2, "the run failed a check"   # layout FAILED
    return batch.history_rows_of(0, steps)[0]


def _pressure_and_positions(batch):
    """The last step's P at the nodes and the ghosts [Pa] (the state keeps the nodes') and
    their positions [m]."""
    p = batch.work.p_next.numpy()[0]
    np.testing.assert_array_equal(p[:batch.N], batch.state.p.numpy()[0, :batch.N])
    return p, batch.model.x.numpy()


@pytest.mark.parametrize("force, n", [((0.0, G), 16), ((3.0, G), 24), ((-2.5, 4.0), 16)],
                         ids=["gravity", "tilted", "sideways_up"])
def test_still_water_under_gravity_stays_still(device, force, n):
    """1,000 steps of a closed box of water at rest under a body force (dt = 0.625 s or
    0.42 s, u* = dt f up to 6 m/s each step): max |u| below 1e-10 m/s at every step (measured
    1e-13 to 3e-13); P = rho f.x + const to round-off at every node and ghost (the ghosts'
    jumps rho f.(x_g - x_src) hold dP/dn = rho f.n), the divergence of u* and u** zero."""
    scene, batch = _batch("still_water", [f"domain.resolution=[{n},{n}]",
                                          f"fluid.body_force={list(force)}"], device, 1000)
    rec = _run(batch, 1000)
    assert batch.creatures[0].dt * np.hypot(*force) > 1.0
    assert rec[:, COLUMN["max_speed"]].max() < 1e-10
    assert rec[:, COLUMN["max_divergence"]].max() < 1e-10
    p, x = _pressure_and_positions(batch)
    hydrostatic = 1000.0 * x @ np.array(force)
    offset = p - hydrostatic
    depth = 1000.0 * np.hypot(*force) * 0.2
    np.testing.assert_allclose(offset, np.median(offset), rtol=0, atol=1e-12 * depth)


def test_still_water_under_gravity_stays_still_with_the_reflection():
    """method.projection = reflect gives back the pressure's impulse less its hydrostatic
    part: still water under a tilted gravity stays below 1e-10 m/s at every one of 200 steps
    (without that exception the odd steps would carry -dt f, 6 m/s)."""
    _, batch = _batch("still_water", ["domain.resolution=[16,16]", f"fluid.body_force=[3.0,{G}]",
                                      "method.projection=reflect"], "cpu", 200)
    rec = _run(batch, 200)
    assert rec[:, COLUMN["max_speed"]].max() < 1e-10


def test_a_lid_driven_cavity_under_gravity_moves_as_without():
    """The lid-driven cavity (Re = 100, 16 x 16, 200 steps) under g = 9.81 m/s^2 downward: the
    velocity that of the cavity without gravity to 1e-12 m/s (the lid: 1 m/s), the pressure
    differs by rho g.x + const to round-off (the moving wall's ghosts carry the jump too)."""
    runs = {}
    for force in ((0.0, 0.0), (0.0, G)):
        _, batch = _batch("cavity", ["domain.resolution=[16,16]",
                                     f"fluid.body_force={list(force)}"], "cpu", 200)
        _run(batch, 200)
        runs[force] = batch.state.u.numpy()[0, :batch.N], *_pressure_and_positions(batch)
    (u0, p0, x), (u1, p1, _) = runs[(0.0, 0.0)], runs[(0.0, G)]
    assert np.abs(u0).max() > 0.1
    np.testing.assert_allclose(u1, u0, rtol=0, atol=1e-12)
    offset = p1 - p0 - 1.0 * G * x[:, 1]
    np.testing.assert_allclose(offset, np.median(offset), rtol=0, atol=1e-10)


def test_a_channel_under_gravity_flows_as_without():
    """Periodic along x, walls below and above: the Poiseuille channel (10 x 20, 300 steps)
    with gravity across it flows as without, to 1e-12 m/s; the pressure differs by rho g y +
    const (the periodic images carry no jump, the corner ghosts the wall's)."""
    runs = {}
    for fy in (0.0, G):
        _, batch = _batch("poiseuille", ["domain.resolution=[10,20]",
                                         f"fluid.body_force=[0.8, {fy}]"], "cpu", 300)
        _run(batch, 300)
        runs[fy] = batch.state.u.numpy()[0, :batch.N], *_pressure_and_positions(batch)
    (u0, p0, x), (u1, p1, _) = runs[0.0], runs[G]
    assert np.abs(u0[:, 0]).max() > 0.1
    np.testing.assert_allclose(u1, u0, rtol=0, atol=1e-12)
    offset = p1 - p0 - 1.0 * G * x[:, 1]
    np.testing.assert_allclose(offset, np.median(offset), rtol=0, atol=1e-10)


@pytest.mark.parametrize("force, projection", [((0.0, G), "project"), ((3.0, G), "project"),
                                               ((3.0, G), "reflect"), ((3.0, G), "closed")],
                         ids=["gravity", "tilted", "tilted_reflect", "tilted_closed"])
def test_water_around_a_body_held_at_rest_stays_still(device, force, projection):
    """A rigid cylinder (R = 25 mm, 32 x 32) held at rest (mass 1e30 kg/m) in water at rest
    under gravity: max |u| below 1e-10 m/s over 100 steps of 10 ms (measured 5e-15), P =
    rho f.x + const at every water node to round-off. Across the pairs the body cuts the
    pressure goes on as the hydrostatic field (their share of eqs. 4 and 5 is known) and the
    wall flux is that of u* - dt f; without that the water next to the body reached 4.5e-3
    m/s in one step of 1 ms (eq. 4 over the kept pairs alone gives a linear field a gradient
    up to g/2 off there). With method.projection = reflect too (the body's velocity and the
    water's reflected, less the hydrostatic part); and with both the reflection and the closed
    wall gradient, the increment remap and the viscous pairs ("closed")."""
    sets = ([f"method.projection={projection}"] if projection != "closed" else
            ["method.projection=reflect", "method.wall_gradient=closed",
             "method.remap=mls2_increment", "method.wall_viscosity=pairs"])
    _, batch = _batch("still_water", ["domain.resolution=[32,32]",
                                      f"fluid.body_force={list(force)}", *sets],
                      device, 100, dt=0.01,
                      stroke=lambda s: strokes.rigid(strokes.circle(0.025, 64), 0.5 * 0.2 / 32))
    batch.bodies.body.mass.fill_(1e30)
    rec = _run(batch, 100)
    assert abs(float(batch.bodies.body.v.numpy()[0])) < 1e-25   # held
    assert rec[:, COLUMN["max_speed"]].max() < 1e-10
    p, x = _pressure_and_positions(batch)
    water = np.flatnonzero(batch.bodies.active.numpy()[0] == 1)
    offset = p[water] - 1000.0 * x[water] @ np.array(force)
    np.testing.assert_allclose(offset, np.median(offset), rtol=0, atol=1e-12 * 1000 * 9.81)


def test_a_bell_scene_with_gravity_along_a_wall_is_refused():
    """The bell's weight is not modelled: under gravity along a walled axis the hydrostatic
    pressure would lift it with nothing pulling it down, so the scene is refused."""
    with pytest.raises(SceneError, match=r"fluid.body_force.*weight is not modelled"):
        load_scene(SCENES / "aurelia_small.toml", [f"fluid.body_force=[0.0, {G}]"])
