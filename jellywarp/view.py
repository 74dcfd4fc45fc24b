"""One creature of a batch as the rest of the code reads it (frames, validations, tests, the
run's summary): host copies of its fields, its place, its eq. 13 means and why it stopped."""

import numpy as np

from jellywarp.fluid import SimulationError
from jellywarp.kernels import layout as L

FAULT_QUANTITY = {L.FAULT_KINETIC: "kinetic_energy", L.FAULT_SPEED: "max_speed",
                  L.FAULT_DIVERGENCE: "max_divergence", L.FAULT_RESIDUAL: "solver_residual"}


class CreatureView:
    """Creature b of ``batch`` (jellywarp.batch.Batch)."""

    def __init__(self, batch, b: int):
        self.batch, self.b = batch, b
        self.model = batch.model
        self.N, self.G, self.h, self.rho = batch.N, batch.G, batch.model.h, batch.model.rho
        self.dt = batch.creatures[b].dt
        self.has_body = batch.bodies.record_fields > 0

    @property
    def step_index(self) -> int:
        return int(self.batch.state.step_count.numpy()[self.b])

    @property
    def time(self) -> float:
        return self.step_index * self.dt

    def velocity(self) -> np.ndarray:
        """Node velocity [m/s] (N, 2)."""
        return self.batch.state.u.numpy()[self.b, : self.N].copy()

    def pressure(self) -> np.ndarray:
        """Node pressure [Pa] (N,)."""
        return self.batch.state.p.numpy()[self.b, : self.N].copy()

    def active_nodes(self) -> np.ndarray:
        """Water nodes (N,) bool: all of them without a body."""
        if not self.has_body:
            return np.ones(self.N, dtype=bool)
        return self.batch.bodies.active.numpy()[self.b].astype(bool)

    def grid_shift(self) -> float:
        """How far the creature's grid has followed its body along y [m]."""
        return self.batch.bodies.grid_shift(self.b) if self.has_body else 0.0

    def nodes(self) -> np.ndarray:
        """The creature's nodes in the world [m] (its grid moves when it follows its body)."""
        return self.model.nodes + [0.0, self.grid_shift()]

    def world_contour(self) -> np.ndarray | None:
        """The body's contour in the world [m], now (None without a body)."""
        if not self.has_body:
            return None
        return self.batch.bodies.world_contour(self.b, self.step_index,
                                               self.batch.creatures[self.b].origin)

    def moved_particles(self) -> np.ndarray:
        """The real particles' moved positions of the last step [m] (in the grid)."""
        return self.batch.work.x_moved.numpy()[self.b, : self.N].copy()

    def projected_velocity(self) -> np.ndarray:
        """u** of the last step at the real nodes [m/s]."""
        return self.batch.work.u_proj.numpy()[self.b, : self.N].copy()

    def eq13_means(self) -> tuple[float, float]:
        """Time means over the creature's steps of the bending energy and of the water's
        kinetic energy (the paper's E^b and E^l), accumulated on the device (a failed step
        excluded)."""
        s = self.batch.progress()
        steps = max(int(s["steps"][self.b]) - int(s["status"][self.b] == L.FAILED), 1)
        sums = self.batch.state.sums.numpy()[self.b]
        return float(sums[0] / steps), float(sums[1] / steps)

    def fault_message(self) -> str | None:
        """Why the creature stopped (None while it has not), naming its step, time and
        quantity."""
        s = self.batch.progress()
        b = self.b
        if s["status"][b] != L.FAILED:
            return None
        step, code, value = int(s["steps"][b]), int(s["fault"][b]), float(s["fault_value"][b])
        where = f"step {step}, t = {step * self.dt:.6g} s"
        if code in FAULT_QUANTITY:
            return f"{where}: {FAULT_QUANTITY[code]} is {value}"
        if code == L.FAULT_CFL:
            umax = value * self.h / self.dt
            return (f"{where}: CFL number {value:.3g} (max |u| = {umax:.4g} m/s) exceeds "
                    f"time.max_cfl = {self.batch.scene.time.max_cfl}")
        if code == L.FAULT_ADDED_MASS:
            return (f"{where}: the added mass came out {value:.4g} kg/m (it must be positive): "
                    "the wall flux and the force are not consistent")
        if code == L.FAULT_STENCIL:
            return (f"{where}: a wall element sees no water node: the body is too close to a "
                    "wall or thinner than the node spacing")
        if code == L.FAULT_INSIDE:
            return f"{where}: {int(value)} particle(s) ended the step inside the body"
        if code == L.FAULT_VELOCITY:
            return f"{where}: the bell's velocity is {value}"
        if code == L.FAULT_SBP:
            return (f"{where}: method.pressure_rows = \"sbp\" could not build its operators "
                    f"beside the body: {self.batch.sbp.failures.get(b, 'no reason kept')}")
        raise SimulationError(f"{where}: unknown fault code {code}")
