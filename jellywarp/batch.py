"""A batch of creatures in one step: 1 to B bodies (or B copies of a fluid-only scene) sharing
one node grid, advanced together (paper sec. 4 and 6; DESIGN.md, "The step").

The batch's state lives in device arrays with a creature index: node fields (B, N + G), each
creature's scalars (B,). A creature keeps the dt it would have alone; one that has run all its
steps, or failed a check, is frozen (its status is no longer RUNNING and every kernel leaves it
alone) while the others go on. A run of one scene is a batch of one.

One step, in order (each phase a flat list of launches; a body adds its launches to the
fluid's phases, it does not re-implement their order):

    placement    the body's contour now, the pairs it cuts, its wall stencils, eq. 9's values
    predictor    viscous predictor u* = u + dt (nu <lap u> + f)                         (eq. 5)
    pressure     eq. 9's right sides (with the wall flux), then on the host the factorization
                 and the back-substitutions; the body's implicit velocity; P = P_a + V P_b
    projection   u** = u* - dt/rho <grad P>, div u**                               (eqs. 4, 8)
    move         the eqs. 10-12 force, the body's move, the particles' move with reflection
                 off the walls and the body, the body's wall samples
    remap        moved particles (and wall samples) -> nodes; nodes under the body
    diagnostics  energy, speed, divergence, the record and its checks; the new state (the grid
                 following the body by whole rows)

The phases read the state (``u``, ``p``, a body's ``active`` and ``distance``, its place and
velocity) and write work arrays; the last kernels commit the work into the state (shifted by
whole rows when the grid follows its body). Two States swapped each step would leave a frozen
creature's state a step stale in one of them; the commit never touches it.

What crosses between host and device inside a step (on CUDA; on the CPU these are the same
memory): eq. 9's values (B x nnz, a body's only), its right sides and solutions (B x (N + 1),
one or two per creature), the status and fault flags (B) and the solver residuals (B); after
the step the run loop reads each creature's status, fault and step count (B each, ``state``).
Records accumulate on the device (``history``) and are read at frames. No device memory is
allocated in a step (the host's solve keeps its own small NumPy temporaries).
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from jellywarp import stroke as strokes
from jellywarp.body import body_state, wall_state
from jellywarp.fluid import FluidModel, SimulationError, initial_velocity
from jellywarp.kernels import bell as KB
from jellywarp.kernels import fluid as K
from jellywarp.scene import Scene
from jellywarp.solvers import make_solver
from jellywarp.timing import PhaseTimer

FIELDS = ("time", "dt", "solver_residual", "kinetic_energy", "max_speed",
          "max_divergence_before", "max_divergence")
BODY_FIELDS = ("body_y", "body_v", "added_mass", "bending_energy", "force_wall",
               "force_paper_pressure", "force_paper_viscous", "inside", "reflected")


@dataclass
class Creature:
    """One creature of a batch: its time step [s] and number of steps, and its body, if any:
    its stroke (jellywarp.stroke), the body frame's origin in the box [m], its initial velocity
    [m/s], whether the grid follows it, whether the eqs. 10-12 force drives it, c of eq. 12,
    whether its pressure force is the water's reaction (else the wall elements' pressure)."""

    dt: float
    steps: int
    stroke: strokes.StrokeTable | None = None
    origin: tuple = (0.0, 0.0)
    v0: float = 0.0
    follow: bool = False
    paper_drive: bool = False
    sound_speed: float = 1.0
    reaction: bool = False
    info: dict = field(default_factory=dict)   # what the caller wants kept (sub-steps, ...)


class Batch:
    """B creatures on the grid of ``scene`` on one Warp device: ``step()`` advances all of them."""

    PHASES = ("placement", "factor", "predictor", "pressure", "solve", "projection", "move",
              "remap", "diagnostics")

    def __init__(self, scene: Scene, creatures: list, device: str = "cpu", profile: bool = False,
                 history_rows: int = 4096):
        if not creatures:
            raise ValueError("a batch needs at least one creature")
        has_body = [c.stroke is not None for c in creatures]
        if any(has_body) and not all(has_body):
            raise ValueError("the creatures of a batch all have a body or none has")
        self.scene = scene
        self.creatures = list(creatures)
        self.device = wp.get_device(device)
        self.profile = profile
        self.timer = PhaseTimer(self.PHASES, self.device, profile)
        self.timings = self.timer.totals
        self.setup_timings = {}
        self.solver = make_solver(scene.solver.name)   # a missing backend stops before any work
        t0 = time.perf_counter()
        self.model = m = FluidModel(scene, self.device)
        self.setup_timings["model"] = time.perf_counter() - t0
        self.B, self.N, self.G = len(creatures), m.N, m.G
        self.has_body = all(has_body)
        self.launches = 0         # launches of the last step (the same for every B)
        self.steps_taken = 0      # steps of the batch (a running creature's own step count)
        self._allocate(history_rows)
        self._initial_state()
        t1 = time.perf_counter()
        p = m.pattern
        self.solver.analyse(p.row_start, p.columns, p.canonical)
        if not self.has_body:
            self.solver.factor(p.canonical)   # a fluid-only grid's matrix never changes
        self.setup_timings["factor"] = time.perf_counter() - t1

    # ---------------------------------------------------------------------------- set-up
    def _allocate(self, history_rows: int) -> None:
        m, dev, B, N, NG = self.model, self.device, self.B, self.N, self.N + self.G
        vec = dict(dtype=wp.vec2d, device=dev)
        f64 = dict(dtype=wp.float64, device=dev)
        i32 = dict(dtype=wp.int32, device=dev)
        c = self.creatures
        # per-creature scalars
        self.dt = wp.array(np.array([x.dt for x in c]), **f64)
        self.n_steps = wp.array(np.array([x.steps for x in c], dtype=np.int32), **i32)
        self.step_count = wp.zeros(B, **i32)
        self.status = wp.zeros(B, **i32)
        self.fault = wp.zeros(B, **i32)
        self.fault_value = wp.zeros(B, **f64)
        self.residual = wp.zeros(B, **f64)
        self.rows = wp.zeros(B, **i32)          # rows the grid moved this step (0 without follow)
        self.acc = wp.zeros((B, K.NUM_ACC), **f64)
        self.sums = wp.zeros((B, 2), **f64)     # sums of bending energy and kinetic energy
        # state and work arrays of the water
        self.u = wp.zeros((B, NG), **vec)
        self.p = wp.zeros((B, NG), **f64)
        self.u_star = wp.zeros((B, NG), **vec)
        self.u_proj = wp.zeros((B, NG), **vec)
        self.u_next = wp.zeros((B, NG), **vec)
        self.p_next = wp.zeros((B, NG), **f64)
        self.div_before = wp.zeros((B, N), **f64)
        self.div_after = wp.zeros((B, N), **f64)
        self.rhs_a = wp.zeros((B, N + 1), **f64)
        self.sol_a = wp.zeros((B, N + 1), **f64)
        fields = len(FIELDS) + (len(BODY_FIELDS) if self.has_body else 0)
        self.history_rows = max(1, min(history_rows, max(x.steps for x in c)))
        self.history = wp.zeros((B, self.history_rows, fields), **f64)
        if self.has_body:
            self._allocate_body()
        else:
            self.mw = 0
            self.rhs_b = self.sol_b = wp.zeros((0, 0), **f64)
            self.values = None
            self.cut = wp.zeros((0, 0, 0), dtype=wp.uint8, device=dev)
            self.active = self.active_next = wp.zeros((0, 0), **i32)
            self.distance = self.distance_next = wp.zeros((0, 0), **f64)
            self.contour = self.contour_next = wp.zeros((B, 0), **vec)
            self.v_pressure = wp.zeros(0, **f64)
        # the moved particles (and a body's wall samples), hashed with the creature as group
        self.samples = NG + self.mw
        self.x_moved = wp.zeros((B, self.samples), **vec)
        self.u_moved = wp.zeros((B, self.samples), **vec)
        self.moved_points = wp.zeros((B, self.samples), dtype=wp.vec3, device=dev)
        groups = np.repeat(np.arange(B, dtype=np.int32), self.samples)
        self.groups = wp.array(groups, **i32)
        self.moved_hash = wp.HashGrid(*m.hash_dims, device=dev)
        self.moved_hash.reserve(B * self.samples, with_groups=True)
        self.x_moved_flat = self.x_moved.flatten()
        self.u_moved_flat = self.u_moved.flatten()
        self.moved_points_flat = self.moved_points.flatten()
        # host views of what crosses for the solve (the same memory on the CPU)
        self._host = {}
        for name in ("status", "fault", "residual", "rhs_a", "sol_a", "rhs_b", "sol_b", "values"):
            array = getattr(self, name)
            if array is None or array.size == 0:
                continue
            if self.device.is_cpu:
                self._host[name] = (array, array.numpy())
            else:
                mirror = wp.zeros(array.shape, dtype=array.dtype, device="cpu", pinned=True)
                self._host[name] = (mirror, mirror.numpy())

    def _allocate_body(self) -> None:
        m, dev, B, N = self.model, self.device, self.B, self.N
        vec = dict(dtype=wp.vec2d, device=dev)
        f64 = dict(dtype=wp.float64, device=dev)
        i32 = dict(dtype=wp.int32, device=dev)
        tables = [c.stroke for c in self.creatures]
        self.stroke = strokes.upload(tables, dev)
        self.tables = tables
        self.mw = max(t.wall_x.shape[1] for t in tables)
        self.contour_nodes = tables[0].contour.shape[1]
        self.margin = self.scene.method.inactive_band * m.h   # nodes this close are inactive
        # a node farther than this from the contour has no pair through it nor to a margin node
        self.reach = m.re_largest * 1.01 + self.margin
        self.near_within = m.remap_radius * 1.01 + self.margin
        self.cutoff = max(self.reach, self.near_within)   # exact node distances within it
        self.body = body_state(self.creatures, m.rho, dev)
        self.any_reaction = any(c.reaction for c in self.creatures)
        method = self.scene.method
        self.linear_wall = int(method.wall_interpolation == "linear")   # kernel flags
        self.slip_wall = int(method.body_wall == "slip")
        self.v_pressure = self.body.v_pressure
        self.wall = wall_state(B, self.mw, dev)
        self.active = wp.zeros((B, N), **i32)
        self.active_next = wp.zeros((B, N), **i32)
        self.distance = wp.zeros((B, N), **f64)
        self.distance_next = wp.zeros((B, N), **f64)
        self.cut = wp.zeros((B, N, m.width), dtype=wp.uint8, device=dev)
        self.contour = wp.zeros((B, self.contour_nodes), **vec)
        self.contour_next = wp.zeros((B, self.contour_nodes), **vec)
        self.box = wp.zeros((B, 2), **vec)
        self.box_next = wp.zeros((B, 2), **vec)
        self.values = wp.zeros((B, m.pattern.nnz), **f64)
        self.rhs_b = wp.zeros((B, N + 1), **f64)
        self.sol_b = wp.zeros((B, N + 1), **f64)

    def _initial_state(self) -> None:
        m = self.model
        u0 = np.concatenate([initial_velocity(self.scene, m.nodes), np.zeros((self.G, 2))])
        self.u.assign(np.repeat(u0[None], self.B, axis=0))
        if self.has_body:   # where each body is at t = 0: its nodes and their distance to it
            self._launch(KB.place_contour, (self.B, self.contour_nodes),
                         [self.stroke, self.step_count, 0, self.body, self.status, self.contour,
                          self.box])
            self._launch(KB.classify_nodes, (self.B, self.N),
                         [m.x, self.contour, self.box, self.margin, self.cutoff, self.status,
                          self.active, self.distance])

    # ---------------------------------------------------------------------------- the step
    def _launch(self, kernel, dim, inputs) -> None:
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.device)
        self.launches += 1

    def _zero(self, array) -> None:
        array.zero_()
        self.launches += 1

    def _tick(self, phase: str, t: float) -> float:
        if self.profile:
            wp.synchronize_device(self.device)
        now = time.perf_counter()
        self.timings[phase] += now - t
        return now

    def step(self) -> None:
        """Advance every running creature by its own dt: the phases in order."""
        self.launches = 0
        clock = time.perf_counter()
        self._zero(self.acc)
        for phase in (self.placement, self.predictor, self.pressure, self.projection, self.move,
                      self.remap, self.diagnostics):
            clock = phase(clock)
        self.steps_taken += 1

    def placement(self, clock: float = 0.0) -> float:
        """The body's contour now, the neighbour pairs it cuts, its wall stencils, and eq. 9's
        values in their fixed pattern (a fluid-only batch has nothing to place)."""
        if not self.has_body:
            return clock
        m, B, N, st = self.model, self.B, self.N, self.status
        self._launch(KB.place_contour, (B, self.contour_nodes),
                     [self.stroke, self.step_count, 0, self.body, st, self.contour, self.box])
        self._launch(KB.cut_pairs, (B, N), [m.x, m.nbr, m.count, self.contour, self.reach,
                                            self.distance, self.active, st, self.cut])
        self._launch(KB.wall_stencil, (B, self.mw),
                     [m.node_hash.id, m.grid_points, m.x, self.active, self.contour, self.stroke,
                      self.step_count, self.body, float(m.re_base), self.linear_wall, st,
                      self.wall, self.fault, self.fault_value])
        self._launch(K.pressure_matrix, (B, N),
                     m.operator_args() + [self.cut, m.n0, m.lam, m.row_start, m.pair_slot,
                                          m.diag_slot, m.pattern.level, self.active, st,
                                          self.values])
        return self._tick("placement", clock)

    def predictor(self, clock: float = 0.0) -> float:
        """u* = u + dt (nu <lap u> + f), eq. 5, ghosts filled before and after."""
        m, B, N, G, st = self.model, self.B, self.N, self.G, self.status
        ghosts = [m.ghost_src, m.ghost_scale, m.ghost_shift, N, st]
        self._launch(K.ghost_vectors, (B, G), [self.u] + ghosts)
        self._launch(K.viscous_predictor, (B, N),
                     m.operator_args() + [self.cut, m.n0, m.lam, self.u, m.nu, m.force, self.dt,
                                          st, self.u_star])
        self._launch(K.ghost_vectors, (B, G), [self.u_star] + ghosts)
        return self._tick("predictor", clock)

    def pressure(self, clock: float = 0.0) -> float:
        """Eq. 9: its right sides (with the body's wall flux) on the device, the factorization
        and back-substitutions on the host, then the body's implicit velocity and
        P = P_a + V P_b, ghosts filled."""
        m, B, N, G, st = self.model, self.B, self.N, self.G, self.status
        self._launch(K.pressure_rhs, (B, N),
                     m.operator_args() + [self.cut, m.n0, self.u_star, m.rho, self.dt,
                                          self.active, st, self.div_before, self.rhs_a])
        if self.has_body:
            self._zero(self.rhs_b)
            self._launch(KB.wall_source, (B, self.mw),
                         [self.wall, self.u_star, self.stroke, self.step_count, m.cell_area,
                          m.rho, self.dt, st, self.rhs_a, self.rhs_b])
        clock = self._tick("pressure", clock)
        clock = self._solve(clock)
        if self.has_body:
            self._launch(KB.wall_pressure_force, (B, self.mw),
                         [self.wall, self.sol_a, self.sol_b, self.stroke, self.step_count,
                          self.body, st, self.acc])
            if self.any_reaction:
                self._launch(KB.reaction_force, (B, N),
                             m.operator_args() + [self.cut, m.n0, self.sol_a, self.sol_b,
                                                  self.active, self.distance, self.reach,
                                                  m.cell_area, self.body, st, self.acc])
            self._launch(KB.implicit_body_velocity, B, [self.acc, self.body, self.dt, st,
                                                        self.fault, self.fault_value])
        self._launch(K.combine_pressure, (B, N), [self.sol_a, self.sol_b, self.v_pressure, st,
                                                  self.p_next])
        self._launch(K.ghost_scalars, (B, G), [self.p_next, m.ghost_src, N, st])
        return self._tick("pressure", clock)

    def projection(self, clock: float = 0.0) -> float:
        """u** = u* - dt/rho <grad P>, eqs. 4 and 8, ghosts filled; div u**."""
        m, B, N, G, st = self.model, self.B, self.N, self.G, self.status
        ops = m.operator_args()
        self._launch(K.projection, (B, N), ops + [self.cut, m.n0, self.p_next, self.u_star, m.rho,
                                                  self.dt, st, self.u_proj])
        self._launch(K.ghost_vectors, (B, G), [self.u_proj, m.ghost_src, m.ghost_scale,
                                               m.ghost_shift, N, st])
        self._launch(K.divergence, (B, N), ops + [self.cut, m.n0, self.u_proj, st,
                                                  self.div_after])
        return self._tick("projection", clock)

    def move(self, clock: float = 0.0) -> float:
        """The body (by the eqs. 10-12 force or its implicit velocity), then the particles by
        dt u**, reflected off the box's walls and the moved body; the body's wall samples; the
        ghosts of it all and the points of the hash grid."""
        m, B, N, G, st = self.model, self.B, self.N, self.G, self.status
        body, stroke = (self.body, self.stroke) if self.has_body else (None, None)
        if body:
            self._launch(KB.paper_wall_force, (B, self.mw),
                         [self.wall, m.x, self.u_proj, self.p_next, stroke, self.step_count,
                          body, float(m.re_base), m.h, m.rho, st, self.acc])
            self._launch(KB.move_body, B, [self.acc, body, self.dt, st])
        g = m.grid
        self._launch(K.advect_in_box, (B, N), [m.x, self.u_proj, self.dt, wp.vec2d(*g.lo),
                                               wp.vec2d(*g.hi), int(g.periodic[0]),
                                               int(g.periodic[1]), st, self.x_moved,
                                               self.u_moved])
        if body:
            self._launch(KB.hide_inactive, (B, N), [self.active, st, self.x_moved])
            self._launch(KB.place_contour, (B, self.contour_nodes),
                         [stroke, self.step_count, 1, body, st, self.contour_next, self.box_next])
            self._launch(KB.reflect_off_contour, (B, N),
                         [self.x_moved, self.u_moved, self.contour_next, self.box_next, stroke,
                          self.step_count, body, st, self.acc])
            self._launch(KB.wall_samples, (B, self.mw),
                         [stroke, self.step_count, body, N + G, 1e-6 * m.h, self.slip_wall,
                          st, self.x_moved, self.u_moved])
        self._launch(K.ghost_positions, (B, G), [self.x_moved, m.ghost_src, m.ghost_mirror,
                                                 m.ghost_offset, N, st])
        self._launch(K.ghost_vectors, (B, G), [self.u_moved, m.ghost_src, m.ghost_scale,
                                               m.ghost_shift, N, st])
        self._launch(K.moved_grid_points, (B, self.samples), [self.x_moved, self.moved_points])
        return self._tick("move", clock)

    def remap(self, clock: float = 0.0) -> float:
        """The moved particles (and wall samples) onto the nodes, each creature's from its own
        (the hash grid's groups); the nodes at the body's new place, those under it moving
        with it; the particles that ended inside it counted."""
        m, B, N, st = self.model, self.B, self.N, self.status
        body = self.body if self.has_body else None
        self.moved_hash.build(self.moved_points_flat, radius=float(m.remap_radius),
                              groups=self.groups)
        self.launches += 1
        if body:
            self._launch(KB.classify_nodes, (B, N), [m.x, self.contour_next, self.box_next,
                                                     self.margin, self.cutoff, st,
                                                     self.active_next, self.distance_next])
        remap = K.remap_mls2 if self.scene.method.remap == "mls2" else K.remap_shepard
        self._launch(remap, (B, N), [self.moved_hash.id, self.x_moved_flat, self.u_moved_flat,
                                     m.x, m.remap_radius, self.contour_next, self.distance_next,
                                     self.near_within if body else 0.0, st, self.u_next])
        if body:
            self._launch(KB.set_inactive_velocity, (B, N), [self.active_next, body, st,
                                                            self.u_next])
            self._launch(KB.count_inside, (B, N), [self.x_moved, self.contour_next,
                                                   self.box_next, st, self.acc])
        return self._tick("remap", clock)

    def diagnostics(self, clock: float = 0.0) -> float:
        """Energy, speed and divergence; the step's record and its checks; the new state (the
        grid following the body by whole rows); the step count and status."""
        m, B, N, st = self.model, self.B, self.N, self.status
        self._launch(K.step_diagnostics, (B, N), [self.u_next, self.div_before, self.div_after,
                                                  self.active_next, m.cell_area, m.rho, st,
                                                  self.acc])
        self._launch(K.record_step, B, [self.acc, self.residual, self.dt, m.h,
                                        self.scene.time.max_cfl, self.step_count, st,
                                        self.fault, self.fault_value, self.history])
        nx = m.grid.nx
        if self.has_body:
            self._launch(KB.record_body, B, [self.acc, self.stroke, self.step_count, self.body,
                                             m.h, st, self.fault, self.fault_value, self.sums,
                                             self.rows, self.history])
            self._launch(KB.commit_body, (B, N), [self.active_next, self.distance_next, self.rows,
                                                  nx, m.h, m.x, self.contour_next,
                                                  self.box_next, self.margin, self.cutoff, st,
                                                  self.active, self.distance])
        self._launch(K.commit_fluid, (B, N), [self.u_next, self.p_next, self.rows, nx, N, st,
                                              self.u, self.p])
        self._launch(K.end_step, B, [self.n_steps, self.fault, self.step_count, st])
        return self._tick("diagnostics", clock)

    def _solve(self, clock: float) -> float:
        """Eq. 9 on the host (UMFPACK): for each running creature without a fault, factor its
        values (a body's, every step) and solve for P_a (and P_b)."""
        host = self._host
        cuda = not self.device.is_cpu
        names = ["status", "fault", "rhs_a"] + (["rhs_b", "values"] if self.has_body else [])
        if cuda:
            for name in names:
                wp.copy(host[name][0], getattr(self, name))
            wp.synchronize_device(self.device)
        status, fault = host["status"][1], host["fault"][1]
        residual = host["residual"][1]
        rhs_a, sol_a = host["rhs_a"][1], host["sol_a"][1]
        canonical = self.model.pattern.canonical
        for b in range(self.B):
            residual[b] = 0.0
            if status[b] != 0 or fault[b] != 0:
                continue
            if self.has_body:
                values = host["values"][1][b]
                try:
                    self.solver.factor(values)
                except np.linalg.LinAlgError:
                    residual[b] = math.inf
                    continue
                clock = self._tick("factor", clock)
                residual[b] = max(self.solver.solve(values, rhs_a[b], sol_a[b]),
                                  self.solver.solve(values, host["rhs_b"][1][b],
                                                    host["sol_b"][1][b]))
            else:
                residual[b] = self.solver.solve(canonical, rhs_a[b], sol_a[b])
            clock = self._tick("solve", clock)
        if cuda:
            for name in ["residual", "sol_a"] + (["sol_b"] if self.has_body else []):
                wp.copy(getattr(self, name), host[name][0])
        return clock

    # ---------------------------------------------------------------------------- checkpoints
    STATE = ("u", "p", "active", "distance", "step_count", "status", "fault", "fault_value",
             "sums")
    BODY_STATE = ("y", "v", "shift")

    def checkpoint(self, b: int) -> dict:
        """Creature b's whole state between steps (host copies): with it a batch of one goes on
        exactly as if it had never stopped (everything else is rebuilt from the scene or
        recomputed in the next step)."""
        out = {name: getattr(self, name).numpy()[b].copy() for name in self.STATE
               if getattr(self, name).size}
        if self.has_body:
            out.update({f"body_{name}": getattr(self.body, name).numpy()[b].copy()
                        for name in self.BODY_STATE})
        out["steps_taken"] = np.array(self.steps_taken)
        return out

    def restore(self, b: int, state: dict) -> None:
        """Creature b put back in (part of) a checkpoint's state, and the batch at its step."""
        def put(array, value):
            host = array.numpy().copy()
            host[b] = value
            array.assign(host)
        for name in self.STATE:
            if name in state:
                put(getattr(self, name), state[name])
        if self.has_body:
            for name in self.BODY_STATE:
                if f"body_{name}" in state:
                    put(getattr(self.body, name), state[f"body_{name}"])
        if "steps_taken" in state:
            self.steps_taken = int(state["steps_taken"])

    # ---------------------------------------------------------------------------- read-back
    def state(self) -> dict:
        """Per creature: status, fault, fault value and steps run (host copies)."""
        return dict(status=self.status.numpy().copy(), fault=self.fault.numpy().copy(),
                    fault_value=self.fault_value.numpy().copy(),
                    steps=self.step_count.numpy().copy())

    def history_rows_of(self, first: int, last: int) -> np.ndarray:
        """Records of batch steps first .. last - 1 (at most history_rows back), (B, n, F)."""
        if last - first > self.history_rows:
            raise ValueError("records were overwritten before they were read")
        rows = np.arange(first, last) % self.history_rows
        return self.history.numpy()[:, rows, :]

    def velocity(self, b: int) -> np.ndarray:
        return self.u.numpy()[b, : self.N].copy()

    def node_pressure(self, b: int) -> np.ndarray:
        return self.p.numpy()[b, : self.N].copy()

    def active_nodes(self, b: int) -> np.ndarray:
        if not self.has_body:
            return np.ones(self.N, dtype=bool)
        return self.active.numpy()[b].astype(bool)

    def grid_shift(self, b: int) -> float:
        """How far creature b's grid has followed its body along y [m]."""
        return float(self.body.shift.numpy()[b]) if self.has_body else 0.0

    def node_positions(self, b: int) -> np.ndarray:
        """Creature b's nodes in the world [m] (its grid moves when it follows its body)."""
        return self.model.nodes + [0.0, self.grid_shift(b)]

    def world_contour(self, b: int) -> np.ndarray:
        """Creature b's contour in the world [m], now."""
        table = self.tables[b]
        k = int(self.step_count.numpy()[b]) % table.rows
        y = float(self.body.y.numpy()[b]) + self.grid_shift(b)
        return table.contour[k] + self.creatures[b].origin + np.array([0.0, y])

    def eq13_means(self, b: int) -> tuple[float, float]:
        """Time means over creature b's steps of the bending energy and of the water's kinetic
        energy (the paper's E^b and E^l), accumulated on the device (a failed step excluded)."""
        s = self.state()
        steps = max(int(s["steps"][b]) - int(s["status"][b] == K.FAILED), 1)
        sums = self.sums.numpy()[b]
        return float(sums[0] / steps), float(sums[1] / steps)

    def fault_message(self, b: int) -> str | None:
        """Why creature b stopped (None while it has not), naming its step, time and quantity."""
        s = self.state()
        if s["status"][b] != K.FAILED:
            return None
        step, code, value = int(s["steps"][b]), int(s["fault"][b]), float(s["fault_value"][b])
        where = f"step {step}, t = {step * self.creatures[b].dt:.6g} s"
        names = {K.FAULT_KINETIC: "kinetic_energy", K.FAULT_SPEED: "max_speed",
                 K.FAULT_DIVERGENCE: "max_divergence", K.FAULT_RESIDUAL: "solver_residual"}
        if code in names:
            return f"{where}: {names[code]} is {value}"
        if code == K.FAULT_CFL:
            umax = value * self.model.h / self.creatures[b].dt
            return (f"{where}: CFL number {value:.3g} (max |u| = {umax:.4g} m/s) exceeds "
                    f"time.max_cfl = {self.scene.time.max_cfl}")
        if code == K.FAULT_ADDED_MASS:
            return (f"{where}: the added mass came out {value:.4g} kg/m (it must be positive): "
                    "the wall flux and the force are not consistent")
        if code == K.FAULT_STENCIL:
            return (f"{where}: a wall element sees no water node: the body is too close to a "
                    "wall or thinner than the node spacing")
        if code == K.FAULT_INSIDE:
            return f"{where}: {int(value)} particle(s) ended the step inside the body"
        if code == K.FAULT_VELOCITY:
            return f"{where}: the bell's velocity is {value}"
        raise SimulationError(f"{where}: unknown fault code {code}")


class CreatureView:
    """One creature of a batch as the rest of the code reads it (frames, validations, tests)."""

    def __init__(self, batch: Batch, b: int):
        self.batch, self.b = batch, b
        self.model = batch.model
        self.N, self.G, self.h, self.rho = batch.N, batch.G, batch.model.h, batch.model.rho
        self.dt = batch.creatures[b].dt

    @property
    def time(self) -> float:
        return int(self.batch.step_count.numpy()[self.b]) * self.dt

    @property
    def step_index(self) -> int:
        return int(self.batch.step_count.numpy()[self.b])

    def nodes(self) -> np.ndarray:
        return self.batch.node_positions(self.b)

    def velocity(self) -> np.ndarray:
        return self.batch.velocity(self.b)

    def pressure(self) -> np.ndarray:
        return self.batch.node_pressure(self.b)

    def active_nodes(self) -> np.ndarray:
        return self.batch.active_nodes(self.b)

    def moved_particles(self) -> np.ndarray:
        """The real particles' moved positions of the last step [m] (in the grid)."""
        return self.batch.x_moved.numpy()[self.b, : self.N].copy()

    def projected_velocity(self) -> np.ndarray:
        """u** of the last step at the real nodes [m/s]."""
        return self.batch.u_proj.numpy()[self.b, : self.N].copy()
