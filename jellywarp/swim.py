"""A bell scene: the stroke, the time step, the swimming body and its fitness (sec. 3-6).

The bell's frame has the margin centre at the origin and the opening toward -y, so it swims
toward +y. ``Swimmer`` joins a FluidSimulation and a MovingBody driven by the scene's
BellKinematics; run.py calls ``step`` and writes what it records.
"""

import math

import numpy as np

from jellywarp.bell import BellKinematics
from jellywarp.body import MovingBody
from jellywarp.scene import Scene, SceneError


def swim_time_step(scene: Scene, kinematics: BellKinematics) -> tuple[float, int, float]:
    """(dt [s], sub-steps per paper step, wall CFL number of the paper step).

    The paper's step is the cycle over bell.steps_per_cycle (or time.dt when set). It is cut
    into the fewest equal sub-steps in which the contour moves no more than time.cfl spacings
    along its normal
    (nor the water at time.velocity_scale, when set), and the explicit viscous term stays
    within time.viscous_number. With bell.auto_substeps = false the paper's step is kept."""
    bell, d = scene.bell, scene.domain
    h = d.size[0] / d.resolution[0]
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
    """Eq. 13: w_v D - w_b E^b - w_e E^l."""
    return weights.w_v * distance - weights.w_b * bending_energy - weights.w_e * energy_loss


class Swimmer:
    """The bell of ``scene`` swimming in ``sim`` (whose dt this sets)."""

    def __init__(self, scene: Scene, sim):
        bell = scene.bell
        self.scene = scene
        self.kinematics = BellKinematics(bell)
        self.period = bell.t_cont + bell.t_exp
        sim.dt, self.substeps, self.wall_cfl = swim_time_step(scene, self.kinematics)
        self.body = MovingBody(sim, self.kinematics.contour, bell.position, follow=bell.follow,
                               drive=bell.drive, sound_speed=bell.sound_speed,
                               bending_energy=self.kinematics.bending_energy)
        self.sim = sim
        self.records = []

    def steps_to(self, end: float) -> int:
        return max(1, round(end / self.sim.dt))

    def step(self):
        record = self.body.step()
        self.records.append(record)
        return record

    def world_contour(self) -> np.ndarray:
        return self.body.world_contour()

    def node_positions(self) -> np.ndarray:
        """The nodes in world coordinates [m] (the grid moves when it follows the bell)."""
        return self.sim.nodes() + [0.0, self.body.domain_shift]

    def results(self) -> dict:
        """Distance per whole cycle and in all [m], mean speed [m/s], the time-mean bending
        energy and energy lost to the water (kinetic energy of the water, J/m), and eq. 13."""
        if not self.records:
            raise SceneError("no step was run")
        t = np.array([r.time for r in self.records])
        y = np.array([r.body_y for r in self.records])
        cycles = int(math.floor(t[-1] / self.period + 1e-9))
        ends = [0.0] + [float(np.interp(k * self.period, t, y)) for k in range(1, cycles + 1)]
        distance = float(y[-1])
        eb = float(np.mean([r.bending_energy for r in self.records]))
        el = float(np.mean([r.kinetic_energy for r in self.records]))
        return dict(distance=distance, mean_speed=distance / t[-1],
                    distance_per_cycle=np.diff(ends), bending_energy=eb, energy_loss=el,
                    fitness=fitness(distance, eb, el, self.scene.fitness),
                    particles_inside=int(sum(r.inside for r in self.records)),
                    particles_reflected=int(sum(r.reflected for r in self.records)),
                    min_added_mass=float(min(r.added_mass for r in self.records)),
                    substeps=self.substeps, wall_cfl=self.wall_cfl)
