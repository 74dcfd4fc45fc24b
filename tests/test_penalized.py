"""method.coupling = penalization (jellywarp.bodies.penalized): the body fraction against a
NumPy transcription, water plus body momentum conserved by every phase but the remap, the
struck cylinder's first step against the panel method's added mass, and the refusals."""

from pathlib import Path

import numpy as np
import pytest

from jellywarp import potential as P
from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.records import COLUMN
from jellywarp.reports.momentum import MomentumBudget
from jellywarp.rigid import RigidMotion
from jellywarp.scene import load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"
R, BOX, V0 = 0.025, 0.2, 0.01


def _batch(n, sets=(), v0=V0, dt=1e-3, steps=3, device="cpu", size=(0.2, 0.2), **kw):
    scene = load_scene(SCENES / "still_water.toml", [
        f"domain.resolution=[{n},{round(n * size[1] / size[0])}]",
        f"domain.size=[{size[0]},{size[1]}]", "method.coupling=penalization", *sets])
    h = size[0] / n
    body = Creature(dt, steps, strokes.rigid(strokes.circle(R, 256), 0.5 * h),
                    origin=(0.1, 0.1), v0=v0, **kw)
    return Batch(scene, [body], device)


def _fraction(x, contour, eps):
    """chi by brute force: the signed distance to every edge, the smooth step."""
    a, b = contour, np.roll(contour, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ikd,kd->ik", x[:, None] - a, ab) / np.einsum("kd,kd->k", ab, ab),
                0, 1)
    d = np.linalg.norm(x[:, None] - (a + t[..., None] * ab), axis=2).min(axis=1)
    inside = np.linalg.norm(x - 0.1, axis=1) < R * np.cos(np.pi / len(contour))
    s = np.where(inside, -d, d) / eps
    chi = 0.5 * (1 - s - np.sin(np.pi * s) / np.pi)
    return np.where(s <= -1, 1.0, np.where(s >= 1, 0.0, chi))


def test_body_fraction_against_numpy(device):
    batch = _batch(40, ["method.body_smoothing=1.5"], device=device)
    chi = batch.bodies.chi.numpy()[0]
    x = batch.model.nodes
    expected = _fraction(x, strokes.circle(R, 256) + 0.1, 1.5 * BOX / 40)
    assert np.abs(chi - expected).max() < 1e-12
    assert chi.min() == 0.0 and chi.max() == 1.0 and 0 < ((chi > 0) & (chi < 1)).sum()


def test_struck_cylinder_conserves_momentum_but_for_the_remap():
    """A box periodic both ways: the predictor, the projection and the penalization change
    water plus body momentum by round-off only; the remap's is the drift (measured -0.53% of
    m V0 over 2 D of travel at 50 x 100)."""
    batch = _batch(25, ["domain.periodic=[true,true]"], dt=0.4, steps=10, size=(0.2, 0.4))
    meter = MomentumBudget(batch)
    start = meter.total()
    for _ in range(10):
        meter.step()
    t = meter.totals
    assert abs(t["predictor"]) + abs(t["pressure_water"]) < 1e-12 * abs(start)
    assert meter.total() - start == pytest.approx(t["remap"], rel=1e-9, abs=1e-18)
    assert abs(t["remap"]) < 0.02 * abs(start)


def test_struck_cylinder_first_step_against_the_added_mass():
    """V1 = M V0 / (M + m_a): m_a within 4% of the box's potential-flow value at 100 x 100
    (measured +3.3% with the default half width of one spacing, +5.6% at 50 x 50; first order
    in the half width: +12% and -1% with 2 and 0.5 spacings at 100 x 100)."""
    batch = _batch(100, steps=1)
    batch.step()
    v1 = float(batch.bodies.body.v.numpy()[0])
    mass = float(batch.bodies.body.mass.numpy()[0])
    ref = P.cylinder_added_mass_in_box(R, (0.1, 0.1), (0, 0), (BOX, BOX), 1000.0, 96)
    assert mass == pytest.approx(1000 * np.pi * R**2, rel=2e-3)
    assert 0.0 < mass * (V0 / v1 - 1) / ref - 1 < 0.04


def test_prescribed_motion_is_followed_and_a_body_at_rest_leaves_still_water_still():
    """The record holds the velocity over each step, and the place after it: the sums of dt v,
    from the first step's velocity on (an impulsive start, v[0] = 1e-4 m/s)."""
    v = np.array([1e-4, 2e-4, 3e-4])     # over steps 0, 1, 2
    batch = _batch(30, v0=0.0, steps=3, motion=RigidMotion(v))
    for _ in range(3):
        batch.step()
    rec = batch.history_rows_of(0, 3)[0]
    assert np.array_equal(rec[:, COLUMN["body_v"]], v)
    assert np.allclose(rec[:, COLUMN["body_y"]], 1e-3 * np.cumsum(v), rtol=1e-12, atol=0)
    assert np.array_equal(rec[:, COLUMN["force_total"]], rec[:, COLUMN["force_wall"]])
    assert np.all(rec[1:, COLUMN["force_total"]] < 0)   # the water resists the acceleration
    rest = _batch(30, v0=0.0, steps=3)
    for _ in range(3):
        rest.step()
    assert not rest.state.u.numpy().any()


def test_a_penalized_body_scene_runs_and_the_scene_checks_refuse_what_it_cannot_hold(
        tmp_path, capsys):
    """jellywarp run of a [body] scene with method.coupling = penalization writes run.h5 with
    frames and the water's force; refused at load, naming the key: the grid following it, a
    free body heavier than the water, the increment remap beside a cut body, the reflection
    beside a penalized body."""
    from jellywarp.cli import main
    scene = str(SCENES / "validation" / "cylinder_free_periodic.toml")
    code = main(["run", scene, "--out", str(tmp_path / "pen"), "--quiet", "--set",
                 "method.coupling=penalization", "--set", "time.end=0.2"])
    assert code == 0
    import h5py
    with h5py.File(tmp_path / "pen" / "run.h5", "r") as f:
        assert f["steps/force_total"].shape[0] > 0 and len(f["frames/time"]) > 0
    for sets, words in ((["method.coupling=penalization", "body.follow=true"], "body.follow"),
                        (["method.coupling=penalization", "body.density_ratio=2"],
                         "body.density_ratio = 1"),
                        (["method.remap=mls2_increment"], "method.remap"),
                        (["method.coupling=penalization", "method.projection=reflect"],
                         "method.projection")):
        args = ["run", scene, "--out", str(tmp_path / "no"), "--quiet"]
        for s in sets:
            args += ["--set", s]
        assert main(args) == 2
        assert words in capsys.readouterr().err
        assert not (tmp_path / "no").exists()


def test_refusals():
    with pytest.raises(ValueError, match="follow"):
        _batch(20, follow=True)
    with pytest.raises(ValueError, match="one value a step"):
        _batch(20, v0=0.0, motion=RigidMotion(np.zeros(2)))
    with pytest.raises(ValueError, match="neutrally"):
        _batch(20, motion=RigidMotion(None, density_ratio=2.0))


def _remap_once(remap, field, n=30, dt=1e-9):
    """u** of ``field`` (a function of the nodes) remapped after a step of ``dt`` by ``remap``:
    water alone in a periodic box, the predictor and projection left out (u* = u** = u)."""
    scene = load_scene(SCENES / "still_water.toml", [
        f"domain.resolution=[{n},{n}]", "domain.periodic=[true,true]", f"method.remap={remap}"])
    batch = Batch(scene, [Creature(dt, 2)], "cpu")
    w = batch.work
    batch.advance_to("pressure")
    u = np.zeros((1, batch.N + batch.G, 2))
    u[0, :batch.N] = field(batch.model.nodes)
    u[0, batch.N:] = u[0, batch.model.ghost_src.numpy()]   # periodic images
    w.u_proj.assign(u)
    names = [name for name, _ in batch.phases]
    for name, actions in batch.phases[names.index("move"):names.index("diagnostics")]:
        for action in actions:
            action()
    return u[0, :batch.N], w.u_next.numpy()[0, :batch.N]


def _nodes(n):
    return (np.stack(np.meshgrid(np.arange(n), np.arange(n)), axis=-1).reshape(-1, 2) + 0.5) \
        * 0.2 / n


def test_increment_remap_leaves_particles_at_rest_and_quadratics_alone():
    """method.remap = mls2_increment: with no move a sheared layer (u_x jumps by 1 m/s, as at
    a penalized body's edge) comes back to round-off, where the plain quadratic fit smooths
    it by the same amount whatever dt (measured 0.017 m/s beside the jump, and 21% of the
    speed beside a cut body with its wall samples, against 0.6% two radii away); a
    quadratic field both fits reproduce."""
    jump = lambda x: np.stack([(x[:, 1] > 0.1) * 1.0, 0 * x[:, 0]], axis=1)
    u, plain = _remap_once("mls2", jump)
    _, increment = _remap_once("mls2_increment", jump)
    assert np.abs(plain - u).max() > 0.01
    assert np.abs(increment - u).max() < 1e-14   # round-off of the two fits
    quad = lambda x: np.stack([x[:, 0] ** 2 - x[:, 1], x[:, 0] * x[:, 1]], axis=1)
    u, plain = _remap_once("mls2", quad, dt=1e-3)
    _, increment = _remap_once("mls2_increment", quad, dt=1e-3)
    inner = np.all(np.abs(_nodes(30) - 0.1) < 0.1 - 4 * 0.2 / 30, axis=1)   # not periodic there
    assert np.abs(plain - increment)[inner].max() < 1e-12


def test_increment_remap_makes_no_new_extremum():
    """method.remap = mls2_increment limited: a sheared layer (u_x 0 below, 1 above) carried
    across its jump by u_y = 0.3 h/dt stays within [0, 1], as the exact transport does; the
    increment unlimited leaves it (measured -0.073 and 1.044: the quadratic fit rings at the
    jump, and the next step's increment builds on it). The limit does not freeze the layer: the
    node half a spacing above the jump takes 0.72, with the limit or without (the fit's
    smearing of the jump)."""
    n, dt = 30, 1e-3
    h = 0.2 / n
    shear = lambda x: np.stack([(x[:, 1] > 0.1) * 1.0, 0 * x[:, 0] + 0.3 * h / dt], axis=1)
    u, moved = _remap_once("mls2_increment", shear, n=n, dt=dt)
    inner = np.all(np.abs(_nodes(n) - 0.1) < 0.1 - 4 * h, axis=1)
    assert moved[inner, 0].min() >= 0.0 and moved[inner, 0].max() <= 1.0
    above = inner & (np.abs(_nodes(n)[:, 1] - (0.1 + 0.5 * h)) < 1e-9)
    assert np.all(moved[above, 0] < 0.8)   # measured 0.724
