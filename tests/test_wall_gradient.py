"""method.wall_gradient = closed (kernels.bell_coupling.wall_gradient) and the increment remap
beside a cut body: the wall's share of eq. 4 against a NumPy transcription, the projection's
largest gain beside the wall (above one with the cut gradient, not with the closed one), the
coasting cylinder whose answer then no longer depends on the number of steps, and the
refusals (the viscous pairs that hold the no-slip with it: tests/test_wall_viscosity.py)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.scene import SceneError, load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"
TOOLS = SCENES.parent / "tools"
R, V0 = 0.025, 0.01
CLOSED = ("method.wall_gradient=closed", "method.remap=mls2_increment",
          "method.wall_viscosity=pairs")


def _cylinder(n, dt, steps, sets=()):
    """A free cylinder of radius R struck to V0 in the middle of the walled 20 cm box."""
    scene = load_scene(SCENES / "still_water.toml", [f"domain.resolution=[{n},{n}]", *sets])
    h = 0.2 / n
    body = Creature(dt, steps, strokes.rigid(strokes.circle(R, 256), 0.5 * h),
                    origin=(0.1, 0.1), v0=V0)
    return Batch(scene, [body], "cpu")


def _projection(batch):
    """u* -> u** of the step under way: tools/near_wall_fit.py's projection_map."""
    spec = importlib.util.spec_from_file_location("near_wall_fit", TOOLS / "near_wall_fit.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool.projection_map(batch)


def test_wall_gradient_against_numpy():
    """u** (closed) - u** (cut) = dt/rho sum_e psi_ie (P_e - P_i) n_e ds_e / A at every node,
    P_e = sum_j psi_je P_j, for the step's own pressure."""
    dt = 2e-3
    batch = _cylinder(30, dt, 3, ["method.wall_gradient=closed"])
    batch.step()
    batch.advance_to("projection")
    w, body, N = batch.work, batch.bodies, batch.N
    closed = w.u_proj.numpy()[0, :N].copy()
    p = w.p_next.numpy()[0]
    names = [name for name, _ in batch.phases]
    projection = batch.phases[names.index("projection")][1][0]   # the cut eq. 4 alone
    projection()
    cut = w.u_proj.numpy()[0, :N]
    wall, table = body.wall, body.tables[0]
    index, psi, count = wall.index.numpy()[0], wall.psi.numpy()[0], wall.count.numpy()[0]
    expected = np.zeros((N, 2))
    m = batch.model
    for e in range(table.wall_x.shape[1]):
        k = index[e, :count[e]]
        pe = psi[e, :count[e]] @ p[k]
        push = table.wall_n[0, e] * table.wall_ds[0, e] * dt / (m.rho * m.cell_area)
        np.add.at(expected, k, (psi[e, :count[e]] * (pe - p[k]))[:, None] * push)
    assert np.count_nonzero(np.abs(expected).sum(axis=1)) > 50
    np.testing.assert_allclose(closed - cut, expected, rtol=0, atol=1e-13 * np.abs(cut).max())


def test_closed_projection_amplifies_no_mode():
    """Power iteration of the projection beside the struck cylinder: with the cut gradient a
    mode within 2 h of the wall grows by more than 1% a projection (measured 1.032 after 150
    iterations), with the closed one no mode grows."""
    gains = {}
    for gradient in ("cut", "closed"):
        batch = _cylinder(40, 6.25e-3, 3, [f"method.wall_gradient={gradient}"])
        batch.advance_to("predictor")
        project = _projection(batch)
        zero = project(np.zeros((batch.N, 2)))
        active = batch.bodies.presence.active.numpy()[0] == 1
        x = np.random.default_rng(1).standard_normal((batch.N, 2))
        x[~active] = 0
        x /= np.linalg.norm(x)
        largest = 0.0
        for _ in range(90):
            y = (project(1e-3 * x) - zero) / 1e-3
            y[~active] = 0
            gain = np.linalg.norm(y)
            largest = max(largest, gain)
            x = y / gain
        gains[gradient] = (gain, largest)
    assert gains["cut"][0] > 1.01, gains
    assert gains["closed"][1] < 1.0 + 1e-9, gains


def test_coasting_cylinder_does_not_count_steps_with_the_closed_wall():
    """The struck cylinder coasting 2 s in water: with the plain remap's smoothing at rest it
    keeps 0.77 of its speed in 20 steps and 0.66 in 80; with the closed wall gradient, the
    increment remap and the viscous pairs 0.845 and 0.846 (and 0.846 in 320 steps, measured)."""
    kept = {}
    for sets in ((), CLOSED):
        for steps in (20, 80):
            batch = _cylinder(40, 2.0 / steps, steps, sets)
            v = []
            for _ in range(steps):
                batch.step()
                v.append(float(batch.bodies.body.v.numpy()[0]))
            kept[sets, steps] = v[-1] / v[0]
    assert kept[(), 20] - kept[(), 80] > 0.08, kept
    assert abs(kept[CLOSED, 20] - kept[CLOSED, 80]) < 0.005, kept
    assert 0.83 < kept[CLOSED, 80] < 0.86, kept


def test_increment_beside_a_cut_body_needs_the_closed_wall_and_the_pairs():
    """Beside a cut body the increment remap needs the closed gradient (stability) and the
    viscous pairs (particles at rest keep their velocity, so nothing else holds the no-slip)."""
    for scene in (SCENES / "validation" / "cylinder_free_periodic.toml",
                  SCENES / "aurelia_small.toml"):
        for sets, words in ((["method.remap=mls2_increment"], "method.wall_gradient"),
                            (list(CLOSED[:2]), "method.wall_viscosity")):
            with pytest.raises(SceneError, match=words):
                load_scene(scene, sets)
        load_scene(scene, list(CLOSED))
    with pytest.raises(SceneError, match="bell.drive"):
        load_scene(SCENES / "aurelia_small.toml", ["method.wall_viscosity=pairs",
                                                   "bell.drive=paper"])
