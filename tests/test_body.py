"""The immersed body's implicit coupling (sec. 4): the added mass of a rigid cylinder, its
coasting, its nodes and pairs, on each device."""

from pathlib import Path

import numpy as np
import pytest

from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.records import COLUMN
from jellywarp.scene import load_scene
from jellywarp.view import CreatureView

SCENES = Path(__file__).resolve().parent.parent / "scenes"
R, BOX = 0.025, 0.2


def _cylinder(n, device="cpu", dt=1e-3, v0=0.0, steps=1, reaction=False, sets=()):
    """A rigid cylinder of radius R in the middle of still water, n x n nodes."""
    scene = load_scene(SCENES / "still_water.toml", [f"domain.resolution=[{n},{n}]", *sets])
    h = BOX / n
    body = Creature(dt, steps, strokes.rigid(strokes.circle(R, 64), 0.5 * h), origin=(0.1, 0.1),
                    v0=v0, reaction=reaction)
    return Batch(scene, [body], device)


def _records(batch, first=0):
    return batch.history_rows_of(first, batch.steps_taken)[0]


def test_cylinder_added_mass_in_a_box(device):
    """rho pi R^2 times the box's confinement factor (that of a circular container of the same
    area, 1.103; the inscribed and circumscribed circles bound it to 1.065-1.133), within 15%
    (measured +2.1% at 50 x 50, +1.1% at 100 x 100); the struck cylinder then shares its momentum,
    V1 = m V0 / (m + m_a), within 5%."""
    v0 = 0.01
    batch = _cylinder(50, device, v0=v0)
    batch.advance_to("pressure")
    body = batch.bodies.body
    added = float(body.added_mass.numpy()[0])
    v1 = float(body.v_implicit.numpy()[0])
    mass = float(body.mass.numpy()[0])
    free = 1000.0 * np.pi * R**2
    expected = free * strokes.confinement_factor(R, BOX)
    assert batch.residual.numpy()[0] < 1e-10
    assert added == pytest.approx(expected, rel=0.15)
    b_in, b_out = BOX / 2, BOX / np.sqrt(2)
    assert (b_out**2 + R**2) / (b_out**2 - R**2) * 0.95 < added / free
    assert added / free < (b_in**2 + R**2) / (b_in**2 - R**2) * 1.05
    assert v1 == pytest.approx(mass * v0 / (mass + expected), rel=0.05)
    # at rest in still water nothing moves
    rest = _cylinder(50, device, v0=0.0)
    rest.advance_to("pressure")
    assert rest.bodies.body.v_implicit.numpy()[0] == 0.0 and not rest.work.p_next.numpy().any()


def test_the_reaction_force_balances_the_waters_pressure_momentum(device):
    """bell.pressure_force = reaction: in a box periodic both ways (nothing else pushes), what
    the projection gives the water and what the pressure gives the struck cylinder sum to zero
    to round-off, where the wall elements' force leaves a remainder. It sees a larger body than
    the wall force: the added mass rho pi R^2 x 1.103 (the confinement of a walled box) is
    +13.2% at 50 x 50 (the wall force: +2.1%) and +6.5% at 100 x 100 (+1.1%): first order in
    h, as if the radius were about 0.4 h larger."""
    def momenta(reaction, periodic=True):
        sets = ["domain.periodic=[true,true]"] if periodic else []
        batch = _cylinder(50, device, v0=0.01, reaction=reaction, sets=sets)
        batch.advance_to("projection")
        active = batch.bodies.active.numpy()[0]
        area = float(batch.model.cell_area) * batch.model.rho
        n, w, bell = batch.N, batch.work, batch.bodies.body
        water = area * np.sum((w.u_proj.numpy()[0, :n, 1] - w.u_star.numpy()[0, :n, 1])
                              * active)
        body = float(bell.mass.numpy()[0]) * (float(bell.v_implicit.numpy()[0]) - 0.01)
        return water, body, float(bell.added_mass.numpy()[0])

    water, body, _ = momenta(True)
    assert abs(body) > 1e-4 and abs(water + body) < 1e-12 * abs(body)
    water, body, _ = momenta(False)
    assert abs(water + body) > 1e-3 * abs(body)
    added = momenta(True, periodic=False)[2]
    expected = 1000.0 * np.pi * R**2 * strokes.confinement_factor(R, BOX)
    assert 1.08 < added / expected < 1.18


@pytest.mark.parametrize("band", [0.3, 0.6])
def test_body_nodes_and_pairs(device, band):
    """Nodes under or within method.inactive_band (0.3 h by default) of the cylinder are
    inactive; every pair of an inactive node, and every pair of an active node to an inactive
    one, is cut."""
    batch = _cylinder(50, device, sets=[f"method.inactive_band={band}"])
    batch.advance_to("placement")
    m = batch.model
    x = m.nodes
    r = np.linalg.norm(x - 0.1, axis=1)
    act = CreatureView(batch, 0).active_nodes()
    assert not act[r < R].any() and act[r > R + band * m.h + 1e-4].all()
    # the polygon's edges lie within 2e-4 m inside the circle: nodes nearer than the band are out
    assert not act[(r > R) & (r < R + band * m.h - 2e-4)].any()
    nbr, count, cut = m.nbr.numpy(), m.count.numpy(), batch.bodies.cut.numpy()[0]
    for i in range(batch.N):
        js = nbr[i, : count[i]]
        kept = cut[i, : count[i]] == 0
        if not act[i]:
            assert not kept.any()
        else:
            real = js < batch.N
            assert act[js[kept & real]].all()


def test_struck_cylinder_coasts_and_no_particle_enters_it(device):
    """A cylinder struck to 1 cm/s in still water: the first step shares its momentum with the
    added mass, then it coasts, slowing as the box's far wall nears, with step-to-step changes
    below 4% of its speed (measured at most 2.6%, early on; nodes switching on and off under
    its edge make it jitter); no moved particle ends a step inside it."""
    batch = _cylinder(40, device, dt=0.1, v0=0.01, steps=20)
    for _ in range(20):
        batch.step()
    rec = _records(batch)
    col = COLUMN
    v = rec[:, col["body_v"]]
    mass = float(batch.bodies.body.mass.numpy()[0])
    expected_v1 = mass * 0.01 / (mass + 1000.0 * np.pi * R**2 * strokes.confinement_factor(R, BOX))
    assert len(v) == 20 and CreatureView(batch, 0).fault_message() is None
    assert v[0] == pytest.approx(expected_v1, rel=0.05)
    assert np.abs(np.diff(v[1:])).max() < 0.04 * v[0]
    assert 0.8 * v[0] < v[-1] < v[0]
    assert rec[:, col["inside"]].sum() == 0
    assert rec[-1, col["body_y"]] == pytest.approx(v.sum() * 0.1, rel=1e-12)


def test_a_body_at_rest_in_still_water_stays_and_leaves_the_water_still(device):
    batch = _cylinder(40, device, dt=0.1, steps=10)
    for _ in range(10):
        batch.step()
    assert abs(_records(batch)[-1, COLUMN["body_y"]]) < 1e-6
    assert np.abs(CreatureView(batch, 0).velocity()).max() < 1e-6


@pytest.mark.parametrize("wall", ["no_slip", "slip"])
def test_wall_samples_carry_the_wall_velocity_unless_the_wall_slips(device, wall):
    """method.body_wall: no_slip puts one remap sample of the wall's velocity at each wall
    element (here the struck cylinder's V, e_y); slip puts none."""
    batch = _cylinder(50, device, v0=0.01, sets=[f"method.body_wall={wall}"])
    batch.advance_to("move")
    first = batch.N + batch.G
    x = batch.work.x_moved.numpy()[0, first:]
    u = batch.work.u_moved.numpy()[0, first:]
    count = batch.bodies.tables[0].wall_count[0]
    if wall == "slip":
        assert (x > 1e8).all()
    else:
        r = np.linalg.norm(x[:count] - (0.1, 0.1 + float(batch.bodies.body.y.numpy()[0])), axis=1)
        assert np.abs(r - R).max() < 2e-4 and (x[count:] > 1e8).all()
        np.testing.assert_allclose(u[:count, 1], float(batch.bodies.body.v.numpy()[0]),
                                   rtol=1e-12)
        np.testing.assert_allclose(u[:count, 0], 0.0, atol=1e-15)
