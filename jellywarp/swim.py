"""A bell scene's creature: its stroke, its time step and its fitness (sec. 3-6).

The bell's frame has the margin centre at the origin and the opening toward -y, so it swims
toward +y. ``kinematics_of`` is the stroke a [bell] describes (the thin-plate one or one
replayed from a file, jellywarp.replay); ``bell_creature`` turns a scene's [bell] into a batch's
Creature (its stroke tabulated once for the run); ``swim_results`` reads a finished creature's
records (docs/design.md).
"""

import math

import numpy as np

from jellywarp.batch import Creature
from jellywarp.records import BODY_FIELDS, FIELDS
from jellywarp.bell import BellKinematics, Kinematics
from jellywarp.numerics import node_spacing
from jellywarp.replay import ReplayKinematics
from jellywarp.scene import Scene, SceneError
from jellywarp.stroke import tabulate


def kinematics_of(bell) -> Kinematics:
    """The stroke a [bell] section describes: the thin-plate one or one replayed from a file."""
    if bell.kinematics == "file":
        return ReplayKinematics(bell)
    return BellKinematics(bell)


def swim_time_step(scene: Scene, kinematics: Kinematics) -> tuple[float, int, float]:
    """(dt [s], sub-steps per paper step, wall CFL number of the paper step).

    The paper's step is the cycle over bell.steps_per_cycle (or time.dt when set). It is cut
    into the fewest equal sub-steps in which the contour moves no more than time.cfl spacings
    along its normal
    (nor the water at time.velocity_scale, when set), and the explicit viscous term stays
    within time.viscous_number. With bell.auto_substeps = false the paper's step is kept."""
    bell = scene.bell
    h = node_spacing(scene)
    period = bell.t_cont + bell.t_exp
    dt_paper = scene.time.dt if scene.time.dt > 0 else period / bell.steps_per_cycle
    speed = max(kinematics.max_normal_speed(), scene.time.velocity_scale)
    wall_cfl = speed * dt_paper / h
    substeps = max(1, math.ceil(wall_cfl / scene.time.cfl - 1e-9))
    if not bell.auto_substeps:
        return dt_paper, 1, wall_cfl
    if scene.fluid.viscosity > 0:
        limit = scene.time.viscous_number * h * h / scene.fluid.viscosity
        substeps = max(substeps, math.ceil(dt_paper / limit - 1e-9))
    return dt_paper / substeps, substeps, wall_cfl


def fitness(distance: float, bending_energy: float, energy_loss: float, weights) -> float:
    """Eq. 13: w_v D - w_b E^b - w_e E^l. A term whose weight is zero is left out, so an
    undefined E^b (NaN: a replayed stroke has no thin-plate map) leaves eq. 13 undefined only
    where it counts."""
    terms = ((weights.w_v, distance), (-weights.w_b, bending_energy),
             (-weights.w_e, energy_loss))
    return float(sum(w * value for w, value in terms if w != 0.0))


def bell_creature(scene: Scene) -> Creature:
    """The bell of ``scene`` as a creature of a batch: its dt and sub-steps, and its stroke
    over one cycle when the cycle is a whole number of steps and the run is longer (else over
    the whole run)."""
    bell = scene.bell
    kinematics = kinematics_of(bell)
    dt, substeps, wall_cfl = swim_time_step(scene, kinematics)
    steps = max(1, round(scene.time.end / dt))
    period = bell.t_cont + bell.t_exp
    per_cycle = period / dt
    periodic = abs(per_cycle - round(per_cycle)) < 1e-6 * per_cycle \
        and round(per_cycle) <= steps + 2   # a run shorter than a cycle needs only its steps
    rows = round(per_cycle) if periodic else steps + 2
    h = node_spacing(scene)
    material = kinematics.material_velocity if bell.wall_tangential == "material" else None
    table = tabulate(kinematics.contour, dt, rows, 0.5 * h, periodic,
                     kinematics.bending_energy, material)
    info = dict(substeps=substeps, wall_cfl=wall_cfl, period=period)
    if bell.kinematics == "file":
        info["area_correction"] = kinematics.area_correction
    return Creature(dt, steps, table, origin=tuple(bell.position), follow=bell.follow,
                    paper_drive=bell.drive == "paper", sound_speed=bell.sound_speed,
                    reaction=bell.pressure_force == "reaction", info=info)


def steadiness(per_cycle, window: int = 5) -> dict:
    """Whether the distance per cycle has settled: the mean of the last ``window`` cycles
    (``steady_distance_per_cycle`` [m]) and its relative change from the ``window`` before
    (``steady_change``); NaN for both with fewer than 2 ``window`` cycles."""
    d = np.asarray(per_cycle, dtype=np.float64)
    if len(d) < 2 * window:
        return dict(steady_distance_per_cycle=float("nan"), steady_change=float("nan"))
    last, before = d[-window:].mean(), d[-2 * window:-window].mean()
    change = (last - before) / abs(before) if before != 0.0 else float("nan")
    return dict(steady_distance_per_cycle=float(last), steady_change=float(change))


def swim_results(records: np.ndarray, eq13_means: tuple, scene: Scene, info: dict) -> dict:
    """Distance per whole cycle and in all [m], mean speed [m/s], the time-mean bending energy
    and energy lost to the water (kinetic energy of the water, J/m), and eq. 13, from a
    creature's step records (n, F) (columns batch.FIELDS + batch.BODY_FIELDS) and its
    device-accumulated eq. 13 means."""
    if len(records) == 0:
        raise SceneError("no step was run")
    col = {name: k for k, name in enumerate(FIELDS + BODY_FIELDS)}
    t, y = records[:, col["time"]], records[:, col["body_y"]]
    period = info["period"]
    cycles = int(math.floor(t[-1] / period + 1e-9))
    ends = [0.0] + [float(np.interp(k * period, t, y)) for k in range(1, cycles + 1)]
    distance = float(y[-1])
    eb, el = eq13_means
    per_cycle = np.diff(ends)
    extra = {k: info[k] for k in ("area_correction",) if k in info}
    return dict(distance=distance, mean_speed=distance / t[-1],
                distance_per_cycle=per_cycle, **steadiness(per_cycle), **extra,
                bending_energy=eb, energy_loss=el,
                fitness=fitness(distance, eb, el, scene.fitness),
                particles_inside=int(records[:, col["inside"]].sum()),
                particles_reflected=int(records[:, col["reflected"]].sum()),
                min_added_mass=float(records[:, col["added_mass"]].min()),
                substeps=info["substeps"], wall_cfl=info["wall_cfl"])
