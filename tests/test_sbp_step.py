"""method.pressure_rows = "sbp" in the step (jellywarp.sbp.step): the struck cylinder keeps the
panel method's added mass, leaves no divergence beside its wall, and in a box periodic both
ways the projection's momentum exchange between water and body is exact; the scenes it cannot
take are refused naming the key."""

from pathlib import Path

import numpy as np
import pytest

from jellywarp.batch import Batch
from jellywarp.body_scene import body_creature
from jellywarp.kernels.layout import ACC_PRESSURE_X, ACC_VISCOUS_Y, FAILED, FAULT_SBP, RUNNING
from jellywarp.records import COLUMN
from jellywarp.reports import coupling_cases as C
from jellywarp.scene import SceneError, load_scene
from jellywarp.view import CreatureView

SCENES = Path(__file__).resolve().parents[1] / "scenes"
SBP = ["method.pressure_rows=sbp", "method.inactive_band=0.01", "method.remap=mls2_increment",
       "method.wall_viscosity=extrapolated"]


def test_struck_cylinder_added_mass_and_no_divergence_beside_the_wall():
    """12.5 nodes per D: the first step's velocity within 2% of M V0 / (M + m_a), m_a the
    panel method's; over three steps D u** = 0 within 2 h of the wall (to round-off), and the
    record's divergence after the projection and solver residual are this projection's."""
    batch = C._cylinder(SCENES / "still_water.toml", (50, 50), 0.01, 3, C.V0, SBP)
    for _ in range(3):
        batch.step()
    log = batch.sbp.log
    mass = float(batch.bodies.body.mass.numpy()[0])
    v1 = mass * C.V0 / (mass + C.box_added_mass())
    assert log[0]["v"] == pytest.approx(v1, rel=0.02)
    h = log[0]["h"]
    assert max(e["div_near"] for e in log) * h / C.V0 < 1e-10
    assert 1e-6 < max(e["div_far"] for e in log) * h / C.V0 < 0.02   # K != D G away from it
    recorded = batch.history_rows_of(0, 3)[0][:, COLUMN["max_divergence"]]
    assert recorded == pytest.approx([max(e["div_near"], e["div_far"]) for e in log])
    residual = batch.history_rows_of(0, 3)[0][:, COLUMN["solver_residual"]]
    assert np.all((residual > 0) & (residual < 1e-8))      # the SBP solve's, not a stale 0


def test_momentum_exchanged_exactly_in_a_periodic_box():
    """A free cylinder struck to V0 in a box periodic both ways: the projection changes the
    water's momentum, rho sum_i V_i (u**_i - u*_i), by exactly minus what it gives the body,
    M (V - V*) (V* its velocity before the pressure acts); along x, where the body is held,
    minus the wall pressure's force on it, which is the recorded x force."""
    sets = ["domain.size=[0.2,0.4]", "domain.periodic=[true,true]", *SBP]
    batch = C._cylinder(SCENES / "still_water.toml", (25, 50), 0.04, 1, C.V0, sets,
                        centre=(0.1, 0.1))
    body, w, N = batch.bodies.body, batch.work, batch.N
    v_before = float(body.v.numpy()[0])
    batch.advance_to("solve")
    P = batch.sbp.last[0]
    active = batch.bodies.active.numpy()[0, :N] == 1
    du = (w.u_proj.numpy()[0, :N] - w.u_star.numpy()[0, :N])[active]
    mass, dt = float(body.mass.numpy()[0]), float(w.dt.numpy()[0])
    viscous = float(w.acc.numpy()[0, ACC_VISCOUS_Y])
    v_new = float(body.v_implicit.numpy()[0])
    water = 1000.0 * P.g.V @ du[:, 1]
    given = mass * (v_new - v_before - dt * viscous / mass)
    assert abs(given) > 0.1 * mass * C.V0           # the strike: V0 down to V1
    assert water == pytest.approx(-given, rel=1e-10)
    # along x the body is held: the water gains minus the wall's pressure force on it
    phi = w.p_next.numpy()[0, :N][active] * dt / 1000.0
    held = 1000.0 * P.g.w * P.g.nq[:, 0] @ (P.g.E @ phi)
    assert 1000.0 * P.g.V @ du[:, 0] == pytest.approx(-held, rel=1e-8, abs=1e-12 * abs(given))
    assert abs(held) > 1e-9 * abs(given)
    assert float(w.acc.numpy()[0, ACC_PRESSURE_X]) == pytest.approx(held / dt, rel=1e-12)


def _at_rest(sets, steps):
    scene = load_scene(SCENES / "validation/cylinder_at_rest.toml",
                       ["domain.resolution=[40,40]", *SBP, *sets])
    batch = Batch(scene, [body_creature(scene, scene.time.dt, steps)], "cpu")
    for _ in range(steps):
        batch.step()
    return scene, batch


def test_a_held_body_in_a_still_column_feels_archimedes_and_the_water_stays_still():
    """Gravity in the closed box, the cylinder held off the lattice's symmetry (10 per D):
    after 20 steps the water is at rest (below 1e-10 m/s) and the wall's force is rho g A of
    its polygon to 1e-10 (G, D and E are exact on the hydrostatic potential)."""
    scene, batch = _at_rest(["body.position=[0.1013,0.1031]"], 20)
    active = batch.bodies.active.numpy()[0, :batch.N] == 1
    assert np.abs(batch.work.u_proj.numpy()[0, :batch.N][active]).max() < 1e-10
    area = abs(C.strokes.rigid(C.rigid.contour_of(scene.body), 1.0).area)
    force = float(batch.bodies.body.force_wall.numpy()[0])
    assert force == pytest.approx(1000.0 * 9.81 * area, rel=1e-10)
    # the pressure is the column's, rho g (y_c - y): its slope -rho g to round-off
    p = batch.work.p_next.numpy()[0, :batch.N][active]
    slope = np.polyfit(batch.sbp.last[0].g.x[:, 1], p, 1)[0]
    assert slope == pytest.approx(-1000.0 * 9.81, rel=1e-10)


def test_a_heavy_cylinder_starts_falling_at_its_buoyant_weight_over_its_whole_mass():
    """Free, twice the water's density, from rest: the first step's velocity is
    dt g (M - rho A) / (M + m_a), m_a the panel method's added mass in the box, within 2%
    (measured -1.6%: a 64-gon at 10 per D)."""
    scene, batch = _at_rest(["body.motion=free", "body.density_ratio=2"], 1)
    mass = float(batch.bodies.body.mass.numpy()[0])
    expected = scene.time.dt * -9.81 * (mass - mass / 2) / (mass + C.box_added_mass())
    assert float(batch.bodies.body.v.numpy()[0]) == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("scene, sets, words", [
    ("validation/cylinder_added_mass", ["method.coupling=penalization"], "method.coupling"),
    ("validation/cylinder_added_mass", ["method.effective_radius=2.5"], "effective_radius"),
    ("aurelia_small", ["bell.drive=paper", "method.wall_viscosity=remap"], "bell.drive"),
    ("aurelia_small", ["bell.pressure_force=reaction"], "bell.pressure_force"),
    ("validation/cylinder_added_mass", ["body.position=[0.05,0.1]", "domain.resolution=[50,50]"],
     "7.5 spacings with the SBP projection"),
])
def test_scenes_it_cannot_take_are_refused_naming_the_key(scene, sets, words):
    with pytest.raises(SceneError) as err:
        load_scene(SCENES / f"{scene}.toml", ["method.pressure_rows=sbp", *sets])
    assert words in str(err.value)


def test_water_alone_is_refused():
    scene = load_scene(SCENES / "still_water.toml", ["method.pressure_rows=sbp"])
    with pytest.raises(SceneError, match="beside a body"):
        Batch(scene, [C.Creature(0.01, 1)], "cpu")


def test_a_creature_whose_operators_cannot_be_built_fails_alone():
    """Two cylinders in one batch, one 5 mm from the box's side (too few water nodes between
    its wall and the side): that creature fails with FAULT_SBP and its reason, the other runs."""
    scene = load_scene(SCENES / "still_water.toml", ["domain.resolution=[50,50]", *SBP])
    h = 0.2 / 50
    stroke = C.strokes.rigid(C.strokes.circle(C.R, 512), 0.5 * h)
    bodies = [C.Creature(0.01, 2, stroke, origin=origin, v0=C.V0)
              for origin in ((0.1, 0.1), (C.R + 0.005, 0.1))]
    batch = Batch(scene, bodies, "cpu")
    batch.step()
    status, fault = batch.state.status.numpy(), batch.state.fault.numpy()
    assert status[0] == RUNNING and (status[1], fault[1]) == (FAILED, FAULT_SBP)
    assert "too few water nodes" in CreatureView(batch, 1).fault_message()
    batch.step()
    assert batch.state.step_count.numpy().tolist() == [2, 0]   # frozen in its first step


def test_momentum_budget_in_the_projections_volumes():
    """The momentum report's count in the SBP volumes: with no viscous force on the wall the
    projection's share on the water and the body's cancel to round-off each step, and the
    shares add up to the drift counted from the state."""
    from jellywarp.reports.momentum import MomentumBudget
    sets = ["domain.size=[0.2,0.4]", "domain.periodic=[true,true]", "method.pressure_rows=sbp",
            "method.inactive_band=0.01"]
    batch = C._cylinder(SCENES / "still_water.toml", (25, 50), 0.04, 4, C.V0, sets,
                        centre=(0.1, 0.1))
    meter = MomentumBudget(batch)
    peak = meter.body()
    for _ in range(3):
        meter.step()
    v = dict(meter.volume_totals)
    assert abs(v["pressure_water"]) > 0.1 * peak
    assert abs(v["pressure_water"] + v["pressure_body"]) < 1e-10 * peak
    # the next step counts the state at its start: the three steps' shares and the third's
    # transport, which it adds
    meter.step()
    transport = meter.volume_totals["transport"] - v["transport"]
    assert meter.volume_drift == pytest.approx(sum(v.values()) + transport, abs=1e-12 * peak)


def test_oscillating_cylinder_at_a_coarse_grid():
    """cylinder_oscillating at 4 nodes per diameter through SBP (seconds): Morison's C_d and
    C_i within 10% of Dutsch et al.'s (measured 2.025, -3.1%; 1.537, +6.0%)."""
    row = C.oscillating(SCENES, 4, sets=SBP)
    assert abs(row["value"] / 2.09 - 1) < 0.1 and abs(row["ci"] / 1.45 - 1) < 0.1
