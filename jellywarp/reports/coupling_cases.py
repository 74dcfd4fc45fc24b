"""The known-answer cases of `jellywarp report coupling` (jellywarp.reports.coupling): each runs
one grid and returns its row (the measured value, the known answer, the error, the run time).

    added_mass         a cylinder accelerated from rest in a walled box: the coupling's added
                       mass (the implicit drive's P_b force per unit acceleration, sec. 4)
                       against the boundary-element value for the same box (jellywarp.potential);
                       added_mass_penalized: the same with method.coupling = penalization
    momentum_cylinder  a free cylinder struck to V0 in still water, a box periodic both ways,
                       the grid not following: water plus body momentum over 2 D of travel
    momentum_bell      aurelia swimming from rest in the same kind of box, 5 cycles
    divergence         max |div u**| h / U after the projection, U the body's largest wall
                       speed, at a scene's own grid (the water next to the body dominates it)
    coasting           a struck cylinder coasting 2 s at three time steps: the same answer
                       whatever dt (and _penalized, _penalized_increment)
    archimedes, oscillating, towed   the [body] scenes of scenes/validation (below)
"""

import functools
import math
import tempfile
import time

import h5py
import numpy as np

from jellywarp import potential, rigid
from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.records import COLUMN
from jellywarp.reports.momentum import MomentumBudget
from jellywarp.run import run_scene
from jellywarp.scene import load_scene
from jellywarp.swim import bell_creature, kinematics_of

RHO = 1000.0
R, BOX = 0.025, 0.2          # the cylinder cases: D = 5 cm in a 20 cm box
V0 = 0.01                    # m/s, the struck cylinder's speed
BELL_BOX = ["domain.size=[0.4,0.44]", "bell.position=[0.2,0.2]", "bell.follow=false"]


def _row(case, per_diameter, h, value, reference, error, seconds, **extra) -> dict:
    return dict(case=case, per_diameter=per_diameter, h_mm=1e3 * h, value=value,
                reference=reference, error=error, seconds=seconds, **extra)


def _cylinder(scene_path, n: tuple, dt: float, steps: int, v0: float, sets=(), centre=None,
              device="cpu") -> Batch:
    """A rigid circular cylinder of radius R (the same 512-gon on every grid: its area is
    2.5e-5 short of the circle's) at ``centre`` in the scene's water, n nodes along x and y."""
    scene = load_scene(scene_path, [f"domain.resolution=[{n[0]},{n[1]}]", *sets])
    h = scene.domain.size[0] / n[0]
    nodes = 512
    centre = centre or tuple(np.asarray(scene.domain.size) / 2)
    body = Creature(dt, steps, strokes.rigid(strokes.circle(R, nodes), 0.5 * h), origin=centre,
                    v0=v0)
    return Batch(scene, [body], device)


def added_mass(scenes, n: int, device="cpu", sets=()) -> dict:
    """The first step's added mass at n x n nodes against the panel method's (relative): the
    implicit drive's own (sec. 4); with method.coupling = penalization, m_a = M (V0 / V1 - 1)
    from the struck cylinder's first step (V1 = M V0 / (M + m_a), M the water it covers)."""
    start = time.perf_counter()
    batch = _cylinder(scenes / "still_water.toml", (n, n), 1e-3, 1, V0, sets, device=device)
    body = batch.bodies.body
    if batch.scene.method.coupling == "penalization":
        batch.step()
        measured = float(body.mass.numpy()[0]) * (V0 / float(body.v.numpy()[0]) - 1.0)
    else:
        batch.advance_to("pressure")
        measured = float(body.added_mass.numpy()[0])
    seconds = time.perf_counter() - start
    reference = box_added_mass()
    return _row("added_mass", 2 * R * n / BOX, BOX / n, measured, reference,
                measured / reference - 1, seconds, unit="kg/m")


@functools.cache
def box_added_mass() -> float:
    """The panel method's added mass of the cylinder in the walled 20 cm box [kg/m] (once)."""
    return potential.cylinder_added_mass_in_box(R, (BOX / 2, BOX / 2), (0, 0), (BOX, BOX), RHO)


def momentum_cylinder(scenes, n: int, device="cpu", sets=()) -> dict:
    """The struck cylinder coasting 2 D in a 20 x 40 cm box periodic both ways: the largest
    drift of water plus body momentum over the body's initial momentum, each phase's share."""
    start = time.perf_counter()
    h = BOX / n
    dt = 0.5 * h / V0
    steps = int(round(2 * 2 * R / V0 / dt))
    batch = _cylinder(scenes / "still_water.toml", (n, 2 * n), dt, steps, V0, centre=(0.1, 0.1),
                      sets=["domain.size=[0.2,0.4]", "domain.periodic=[true,true]", *sets],
                      device=device)
    return _momentum("momentum_cylinder", batch, steps, 2 * R / h, h, start)


def momentum_bell(scenes, per_20cm: int, cycles: int = 5, device="cpu", sets=()) -> dict:
    """aurelia from rest in a 40 x 44 cm box periodic both ways, the grid not following: the
    largest drift of water plus bell momentum over ``cycles`` over the bell's peak momentum."""
    start = time.perf_counter()
    scene = load_scene(scenes / "aurelia.toml", BELL_BOX + [
        "domain.periodic=[true,true]",
        f"domain.resolution=[{2 * per_20cm},{round(2.2 * per_20cm)}]", *sets])
    creature = bell_creature(scene)
    steps = cycles * round(creature.info["period"] / creature.dt)
    batch = Batch(scene, [creature], device)
    h = 0.2 / per_20cm
    return _momentum("momentum_bell", batch, steps, scene.bell.diameter / h, h, start)


def _momentum(case, batch, steps, per_diameter, h, start) -> dict:
    meter = MomentumBudget(batch)
    initial = meter.body()
    drift, peak, in_volumes = 0.0, abs(initial), 0.0
    for _ in range(steps):
        meter.step()
        drift = max(drift, abs(sum(meter.totals.values())))
        in_volumes = max(in_volumes, abs(meter.volume_drift))
        peak = max(peak, abs(meter.body()))
        if batch.state.status.numpy()[0] != 0:
            break
    shares = {f"share_{k}": v / peak for k, v in meter.totals.items()}
    if meter.sbp is not None:     # the same counted in the SBP projection's volumes
        shares["drift_in_volumes"] = in_volumes / peak
        shares.update({f"volumes_{k}": v / peak for k, v in meter.volume_totals.items()})
    return _row(case, per_diameter, h, drift / peak, 0.0, drift / peak,
                time.perf_counter() - start, unit="of peak m V", **shares)


def divergence(scenes, name: str, cycles: float = 1.0, device="cpu", sets=()) -> dict:
    """A bell scene at its own grid for ``cycles``: max over the steps of max |div u**| h / U
    (U: the wall's largest normal speed plus the bell's largest speed), and the median over the
    steps of max |div u**| / max |div u*|."""
    start = time.perf_counter()
    scene = load_scene(scenes / f"{name}.toml", list(sets))
    creature = bell_creature(scene)
    steps = int(round(cycles * creature.info["period"] / creature.dt))
    batch = Batch(scene, [creature], device)
    for _ in range(steps):
        batch.step()
    rec = batch.history_rows_of(0, batch.steps_taken)[0]
    h = scene.domain.size[0] / scene.domain.resolution[0]
    wall = kinematics_of(scene.bell).max_normal_speed()
    speed = wall + np.abs(rec[:, COLUMN["body_v"]]).max()
    after, before = rec[:, COLUMN["max_divergence"]], rec[:, COLUMN["max_divergence_before"]]
    value = float(after.max() * h / speed)
    return _row(f"divergence_{name}", scene.bell.diameter / h, h, value, 0.0, value,
                time.perf_counter() - start, unit="max|div u**| h/U",
                ratio_median=float(np.median(after / np.maximum(before, 1e-300))))


# ------------------------------------------------------------- the [body] scenes' known answers
DUTSCH = dict(cd=2.09, ci=1.45)            # Dutsch et al. 1998, Re = 100, KC = 5
DRAG = {20: 2.05, 40: 1.52}                # Dennis & Chang 1970, unbounded
TOWED = {20: "cylinder_towed_re20", 40: "cylinder_towed_re40"}


def _body_run(scenes, name: str, per_diameter: int, device: str, sets=()) -> tuple:
    """scenes/validation/NAME.toml with ``sets`` at ``per_diameter`` nodes per body diameter
    (whatever resolution the sets name): (scene, the step records by field name, seconds)."""
    path = scenes / "validation" / f"{name}.toml"
    base = load_scene(path, list(sets))
    h = base.body.diameter / per_diameter
    n = [round(s / h) for s in base.domain.size]
    scene = load_scene(path, [*sets, f"domain.resolution=[{n[0]},{n[1]}]"])
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        run_scene(scene, tmp, device=device, progress=False)
        with h5py.File(f"{tmp}/run.h5", "r") as f:
            steps = {k: f["steps"][k][...] for k in f["steps"]}
    return scene, steps, time.perf_counter() - start


def morison(t, v, force, rho: float, d: float, first: float) -> tuple:
    """C_d and C_i of Morison's F = -0.5 rho D C_d V|V| - rho (pi D^2/4) C_i dV/dt fitted by
    least squares to the in-line force over t >= ``first``. Each record is a step's: its
    velocity v_n the body's over the step (t_n-1, t_n), its force the step's impulse over dt,
    which takes the water from the last step's velocity to this one's, so centred on t_n-1
    (a pure added mass M records -M (v_n - v_n-1) / dt at t_n). The force is fitted with the
    same pair's mean velocity (v_n + v_n-1) / 2 and its difference (v_n - v_n-1) / dt: both
    centred on t_n-1, where a centred difference of v about t_n would pair the force with the
    motion half a step later (a phase lag that shows as drag: +0.12 on C_d at 80 steps a
    cycle)."""
    t, v, force = (np.asarray(x, dtype=np.float64) for x in (t, v, force))
    mean, accel = 0.5 * (v[1:] + v[:-1]), np.diff(v) / np.diff(t)
    keep = t[1:] >= first
    basis = np.stack([-0.5 * rho * d * mean * np.abs(mean), -rho * np.pi * d * d / 4 * accel],
                     axis=1)
    (cd, ci), *_ = np.linalg.lstsq(basis[keep], force[1:][keep], rcond=None)
    return float(cd), float(ci)


def oscillating(scenes, per_diameter: int, device="cpu", sets=()) -> dict:
    """The in-line oscillating cylinder (Re 100, KC 5): C_d and C_i over cycles 2 and later
    against Dutsch et al.'s; the error is the larger of the two relative errors."""
    scene, s, seconds = _body_run(scenes, "cylinder_oscillating", per_diameter, device, sets)
    b = scene.body
    cd, ci = morison(s["time"], s["body_v"], s["force_total"], scene.fluid.density,
                     b.diameter, 1.0 / b.frequency)
    error = max(abs(cd / DUTSCH["cd"] - 1), abs(ci / DUTSCH["ci"] - 1))
    return _row("oscillating", per_diameter, b.diameter / per_diameter, cd, DUTSCH["cd"], error,
                seconds, unit="C_d (value), C_i in ci", ci=ci, ci_reference=DUTSCH["ci"])


def towed(scenes, per_diameter: int, re: int, device="cpu", sets=(),
          widths=(1.0, 4.0 / 3.0)) -> dict:
    """The towed cylinder at Re: C_d = -F / (rho U^2 D / 2) from the mean force over the second
    half of the run (the grid following the body), in boxes of the scene's width times each of
    ``widths`` (periodic across), extrapolated to an unbounded box by C_d(W) = C_inf + a (D/W)^2
    from the first two (the blockage of a periodic row; at 8 per D and Re 40 boxes of 10 to
    30 D leave this about 1% uncertain, docs/validation.md); one width: that box's C_d. Against
    the unbounded value."""
    path = scenes / "validation" / f"{TOWED[re]}.toml"
    base = load_scene(path, list(sets))
    size, position = base.domain.size, base.body.position
    res = base.domain.resolution
    cds, seconds = [], 0.0
    for k in widths:
        w = size[0] * k
        # square cells until _body_run sets the grid of per_diameter
        box = [f"domain.size=[{w},{size[1]}]", f"body.position=[{w / 2},{position[1]}]",
               f"domain.resolution=[{round(res[0] * k)},{res[1]}]"]
        scene, s, sec = _body_run(scenes, TOWED[re], per_diameter, device, [*sets, *box])
        b = scene.body
        half = len(s["time"]) // 2
        cds.append(float(-s["force_total"][half:].mean()
                         / (0.5 * scene.fluid.density * b.velocity ** 2 * b.diameter)))
        seconds += sec
    if len(widths) > 1:
        q = (np.asarray(widths[:2]) * size[0]) ** 2
        cd = float((cds[0] * q[0] - cds[1] * q[1]) / (q[0] - q[1]))
    else:
        cd = cds[0]
    return _row(f"towed_re{re}", per_diameter, b.diameter / per_diameter, cd, DRAG[re],
                cd / DRAG[re] - 1, seconds, unit="C_d (unbounded: from the boxes in box_cd)",
                box_cd=" ".join(f"{k * size[0] / b.diameter:g}D:{c:.4f}"
                                for k, c in zip(widths, cds)))


def archimedes(scenes, per_diameter: int, device="cpu", sets=()) -> dict:
    """A cylinder held at rest in a resting column under gravity in a closed box: the water's
    force on it against rho g A (A its polygon's area), at the run's end."""
    scene, s, seconds = _body_run(scenes, "cylinder_at_rest", per_diameter, device, sets)
    area = float(abs(strokes.rigid(rigid.contour_of(scene.body), 1.0).area))
    buoyancy = -scene.fluid.density * scene.fluid.body_force[1] * area
    force = float(s["force_total"][-1])
    return _row("archimedes", per_diameter, scene.body.diameter / per_diameter, force, buoyancy,
                force / buoyancy - 1, seconds, unit="N/m",
                max_speed=float(s["max_speed"].max()))


def coasting(scenes, dt: float, device="cpu", sets=()) -> dict:
    """A cylinder struck to V0 coasting 2 s in the walled 20 cm box (40 x 40 nodes, D = 10
    spacings) in steps of ``dt``: V(2 s) / V(after the first step). Its known answer is that
    it does not depend on dt; the error is the change from the coarsest step (the first row)."""
    start = time.perf_counter()
    steps = int(round(2.0 / dt))
    batch = _cylinder(scenes / "still_water.toml", (40, 40), dt, steps, V0, sets, device=device)
    v1 = None
    for _ in range(steps):
        batch.step()
        v1 = v1 or float(batch.bodies.body.v.numpy()[0])
    ratio = float(batch.bodies.body.v.numpy()[0]) / v1
    return _row("coasting", 10.0, BOX / 40, ratio, math.nan, math.nan,
                time.perf_counter() - start, unit="V(2 s) / V1", dt=dt, steps=steps)


def divergence_cylinder(scenes, n: int, device="cpu", sets=()) -> dict:
    """The struck cylinder's first 20 steps of 10 ms in the walled 20 cm box at n x n nodes:
    max over the steps of max |div u**| h / U (U the body's speed, the wall's largest)."""
    start = time.perf_counter()
    batch = _cylinder(scenes / "still_water.toml", (n, n), 0.01, 20, V0, sets, device=device)
    for _ in range(20):
        batch.step()
    rec = batch.history_rows_of(0, batch.steps_taken)[0]
    h = BOX / n
    speed = np.abs(rec[:, COLUMN["body_v"]]).max()
    value = float(rec[:, COLUMN["max_divergence"]].max() * h / speed)
    return _row("divergence_cylinder", 2 * R / h, h, value, 0.0, value,
                time.perf_counter() - start, unit="max|div u**| h/U")
