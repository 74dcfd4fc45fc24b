"""A batch of creatures in one step: 1 to B bodies (or B copies of a fluid-only scene) sharing
one node grid, advanced together (paper sec. 4 and 6; docs/design.md, "One step").

The batch holds the Model (the grid, jellywarp.fluid.FluidModel), the State (what the
creatures need to go on, jellywarp.state), the work arrays of a step (:class:`Work`), the
bodies (jellywarp.bodies: the bells, or the water alone) and the solver of eq. 9
(jellywarp.solvers). A creature keeps the dt it would have alone; one that has run all its
steps, or failed a check, is frozen (its status is no longer RUNNING and every kernel leaves
it alone) while the others go on. A run of one scene is a batch of one.

One step is fixed lists of actions, built once (every array is allocated up front, so the
launches are recorded with their arguments and replayed each step); the bodies add theirs to
the phases they take part in:

    placement    the body's contour now, the pairs it cuts, its wall stencils, eq. 9's values
    predictor    viscous predictor u* = u + dt (nu <lap u> + f)                         (eq. 5)
                 (and the viscous term of the water-body pairs, measured or applied)
    pressure     eq. 9's right sides (with the body's wall flux)
    factor       eq. 9's factorizations (a body's, every step; the water's, once per run)
    solve        its back-substitutions and residuals
    pressure     the body's implicit velocity; P = P_a + V P_b (pressure_rows = sbp: jellywarp.sbp)
    projection   u** = u* - dt/rho <grad P>, div u**                               (eqs. 4, 8)
    move         the body's force and move, the particles' move with reflection off the walls
                 and the body, the body's wall samples
    remap        moved particles (and wall samples) -> nodes; nodes under the body
    diagnostics  energy, speed, divergence, the record and its checks; the new state (the grid
                 following the body by whole rows)

The phases read the state and write work arrays; the last kernels commit the work into the
state. No device memory is allocated in a step. Records accumulate on the device (``history``)
and are read at frames.
"""

import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from jellywarp import stroke as strokes
from jellywarp.bodies import WaterOnly
from jellywarp.bodies.bell import Bells
from jellywarp.bodies.penalized import PenalizedBodies
from jellywarp.bodies.rigid import RigidBodies
from jellywarp.fluid import FluidModel, initial_velocity
from jellywarp.rigid import RigidMotion
from jellywarp.kernels import fluid as K
from jellywarp.kernels import operators as KO
from jellywarp.kernels import remap as KR
from jellywarp.kernels import sparse as KS
from jellywarp.kernels.layout import NUM_ACC, NUM_FLUID_FIELDS
from jellywarp.kernels.structs import BoxWalls, Progress
from jellywarp.sbp.step import install as install_sbp
from jellywarp.scene import Scene
from jellywarp.solvers import make_solver
from jellywarp.state import State, read_state, write_state
from jellywarp.timing import PhaseTimer


@dataclass
class Creature:
    """One creature of a batch: its time step [s] and number of steps, and its body, if any:
    its stroke (jellywarp.stroke), the body frame's origin in the box [m], its initial velocity
    [m/s], whether the grid follows it, whether the eqs. 10-12 force drives it, c of eq. 12,
    whether its pressure force is the water's reaction (else the wall elements' pressure), and a
    rigid body's motion (prescribed or free; None for a bell, which swims)."""

    dt: float
    steps: int
    stroke: strokes.StrokeTable | None = None
    origin: tuple = (0.0, 0.0)
    v0: float = 0.0
    follow: bool = False
    paper_drive: bool = False
    sound_speed: float = 1.0
    reaction: bool = False
    motion: RigidMotion | None = None   # a rigid body's motion (jellywarp.rigid); None: a bell
    info: dict = field(default_factory=dict)   # what the caller wants kept (sub-steps, ...)


class Work:
    """The work arrays of a step (none of them state): each creature's dt and step limit, the
    step's accumulators and rows moved, the fields between phases, eq. 9's right sides and
    solutions (B, k, N + 1), the moved particles and their hash grid, the records."""

    def __init__(self, batch, history_rows: int):
        m, dev, B, N, NG = batch.model, batch.device, batch.B, batch.N, batch.N + batch.G
        vec = dict(dtype=wp.vec2d, device=dev)
        f64 = dict(dtype=wp.float64, device=dev)
        i32 = dict(dtype=wp.int32, device=dev)
        c, body = batch.creatures, batch.bodies
        self.dt = wp.array(np.array([x.dt for x in c]), **f64)
        self.n_steps = wp.array(np.array([x.steps for x in c], dtype=np.int32), **i32)
        self.running = wp.zeros(B, **i32)       # 1: the creature's step goes on to the solve
        self.rows = wp.zeros(B, **i32)          # rows the grid moved this step (0 without follow)
        self.acc = wp.zeros((B, NUM_ACC), **f64)
        self.u_star = wp.zeros((B, NG), **vec)
        self.u_proj = wp.zeros((B, NG), **vec)
        self.u_next = wp.zeros((B, NG), **vec)
        self.p_next = wp.zeros((B, NG), **f64)
        self.div_before = wp.zeros((B, N), **f64)
        self.div_after = wp.zeros((B, N), **f64)
        k = body.rhs_count
        self.rhs = wp.zeros((B, k, N + 1), **f64)
        self.sol = wp.zeros((B, k, N + 1), **f64)
        self.rhs_a, self.sol_a = self.rhs[:, 0], self.sol[:, 0]
        empty = wp.zeros((0, 0), **f64)
        self.rhs_b, self.sol_b = (self.rhs[:, 1], self.sol[:, 1]) if k > 1 else (empty, empty)
        fields = NUM_FLUID_FIELDS + body.record_fields
        self.history_rows = max(1, min(history_rows, max(x.steps for x in c)))
        self.history = wp.zeros((B, self.history_rows, fields), **f64)
        # the moved particles (and a body's wall samples), hashed with the creature as group
        self.samples = NG + body.samples
        self.x_moved = wp.zeros((B, self.samples), **vec)
        self.u_moved = wp.zeros((B, self.samples), **vec)
        self.moved_points = wp.zeros((B, self.samples), dtype=wp.vec3, device=dev)
        self.groups = wp.array(np.repeat(np.arange(B, dtype=np.int32), self.samples), **i32)
        self.moved_hash = wp.HashGrid(*m.hash_dims, device=dev)
        self.moved_hash.reserve(B * self.samples, with_groups=True)
        self.x_moved_flat = self.x_moved.flatten()
        self.u_moved_flat = self.u_moved.flatten()
        self.moved_points_flat = self.moved_points.flatten()
        if batch.scene.method.remap == "mls2_increment":   # the samples at rest (kernels.remap)
            S = self.samples
            rest = np.zeros((B, S, 2))
            rest[:, :NG] = m.x.numpy()[None]   # the nodes and ghosts; a body's kernel hides some
            self.x_rest = wp.array(rest, **vec)
            self.x_rest_flat = self.x_rest.flatten()
            self.rest_points = wp.array(np.concatenate([rest, np.zeros((B, S, 1))], axis=2)
                                        .astype(np.float32), dtype=wp.vec3, device=dev)
            self.rest_points_flat = self.rest_points.flatten()
            self.rest_hash = wp.HashGrid(*m.hash_dims, device=dev)
            self.rest_hash.reserve(B * S, with_groups=True)
            self.rest_hash.build(self.rest_points_flat, radius=float(m.remap_radius),
                                 groups=self.groups)
            self.u_rest = wp.zeros((B, S), **vec)
            self.u_rest_flat = self.u_rest.flatten()
            self.fit_rest = wp.zeros((B, NG), **vec)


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
        rigid = [c.motion is not None for c in creatures]
        if any(rigid) and not all(rigid):
            raise ValueError("the bodies of a batch are all bells or all rigid")
        self.scene = scene
        self.creatures = list(creatures)
        self.device = wp.get_device(device)
        self.timer = PhaseTimer(self.PHASES, self.device, profile)
        # a missing backend stops before any work; "auto" picks by the device
        self.solver = make_solver(scene.solver.name, self.device)
        t0 = time.perf_counter()
        self.model = m = FluidModel(scene, self.device)
        self.setup_timings = dict(model=time.perf_counter() - t0)
        self.B, self.N, self.G = len(creatures), m.N, m.G
        self.steps_taken = 0      # steps of the batch (a running creature's own step count)
        if not all(has_body):
            kind = WaterOnly
        elif scene.method.coupling == "penalization":
            kind = PenalizedBodies
        else:
            kind = RigidBodies if all(rigid) else Bells
        self.bodies = kind(self)
        self.state = State(self.B, self.N + self.G, self.device, self.bodies.state_arrays())
        self.work = Work(self, history_rows)
        self.grid = m.grid_struct()
        self.counters = Progress()   # the creatures' step, limit, dt, status and fault
        c, s, w = self.counters, self.state, self.work
        c.step, c.n_steps, c.dt, c.status = s.step_count, w.n_steps, w.dt, s.status
        c.fault, c.fault_value = s.fault, s.fault_value
        self.history_rows = self.work.history_rows
        self.values = self.bodies.values   # (B, nnz), or (1, nnz) shared by the batch
        t1 = time.perf_counter()
        if self.solver.needs_band:   # the rows a body can change, the rest factored once
            self.solver.set_band(self.bodies.band_nodes(self))
        self.solver.analyse(m.pattern, self.device, self.B, self.bodies.rhs_count,
                            self.values.shape[0])
        self.residual = self.solver.residual   # (B,): what every solve returns
        if not self.bodies.values_change:   # the water's matrix never changes
            self.work.running.fill_(1)
            self.solver.factor(self.values, self.work.running)
        self.setup_timings["factor"] = time.perf_counter() - t1
        self._initial_state()
        self.phases = self._phases()
        if scene.method.pressure_rows == "sbp":   # eq. 9's rows replaced: jellywarp.sbp.step
            self.phases = install_sbp(self, self.phases)
        # device actions of a step, the solver's aside (the same for every B)
        self.launches = sum(len(actions) for name, actions in self.phases
                            if name not in ("factor", "solve"))
        self.graphs = None   # capture_graphs(): the step as CUDA graphs and the solver's calls

    # ---------------------------------------------------------------------------- set-up
    def kernel(self, kernel, dim, inputs):
        """A launch of ``kernel`` recorded with its arguments, to replay every step."""
        return wp.launch(kernel, dim=dim, inputs=inputs, device=self.device,
                         record_cmd=True).launch

    def zero(self, array):
        return array.zero_

    def _initial_state(self) -> None:
        m = self.model
        u0 = np.concatenate([initial_velocity(self.scene, m.nodes), np.zeros((self.G, 2))])
        self.state.u.assign(np.repeat(u0[None], self.B, axis=0))
        for action in self.bodies.initial(self):
            action()

    def _phases(self) -> list:
        """The step as (phase, actions) in order: the water's launches and the bodies'."""
        m, B, N, G, s, w, body = (self.model, self.B, self.N, self.G, self.state, self.work,
                                  self.bodies)
        grid, now, after = self.grid, body.presence, body.presence_next
        ghosts = [m.ghost_src, m.ghost_scale, m.ghost_shift, N, s.status]
        ghost_vectors = lambda u: self.kernel(K.ghost_vectors, (B, G), [u] + ghosts)
        walls = BoxWalls()
        walls.lo, walls.hi = wp.vec2d(*m.grid.lo), wp.vec2d(*m.grid.hi)
        walls.periodic_x, walls.periodic_y = int(m.grid.periodic[0]), int(m.grid.periodic[1])
        remap = KR.remap_shepard if self.scene.method.remap == "shepard" else KR.remap_mls2
        increment, rest_positions = [], []
        moved = [w.moved_hash.id, w.x_moved_flat, w.u_moved_flat, m.x, m.remap_radius]
        reflecting = int(self.scene.method.projection == "reflect")
        if self.scene.method.remap == "mls2_increment":
            rest_positions = body.rest_positions(self)
            rebuild = [self.kernel(K.moved_grid_points, (B, w.samples),
                                   [w.x_rest, w.rest_points]),
                       self._hashing(w.rest_hash, w.rest_points_flat)]
            increment = ([self.kernel(KR.rest_values, (B, w.samples),
                                      [w.u_proj, w.u_star, m.hydrostatic, w.dt, reflecting,
                                       s.step_count, N + G, w.u_moved, s.status, w.u_rest])]
                         + (rebuild if rest_positions else [])
                         + [self.kernel(KR.remap_mls2, (B, N),
                                        [w.rest_hash.id, w.x_rest_flat, w.u_rest_flat, m.x,
                                         m.remap_radius, now, s.status, w.fit_rest]),
                            self.kernel(KR.remap_increment, (B, N),
                                        moved + [w.u_rest, w.fit_rest, now, after, s.status,
                                                 w.u_next])])
        factor = [self._factor] if body.values_change else []
        return [
            ("placement", [self.zero(w.acc)] + body.placement(self)),
            ("predictor", [ghost_vectors(s.u),
                           self.kernel(K.viscous_predictor, (B, N),
                                       [grid, now, s.u, m.nu, m.force, w.dt, s.status,
                                        w.u_star])]
             + body.predictor(self)
             + [self.kernel(K.ghost_predicted, (B, G),
                            [w.u_star, m.ghost_src, m.ghost_scale, m.ghost_shift,
                             m.hydrostatic, w.dt, N, s.status])]),
            ("pressure", [self.kernel(K.pressure_rhs, (B, N),
                                      [grid, now, w.u_star, m.rho, w.dt, m.ghost_jump,
                                       m.hydrostatic_gradient, s.status, w.div_before,
                                       w.rhs_a])]
             + body.pressure_sources(self)
             + [self.kernel(KS.solvable, B, [s.status, s.fault, w.running])]),
            ("factor", factor),
            ("solve", [self._solve]),
            ("pressure", body.pressure_forces(self)
             + [self.kernel(K.combine_pressure, (B, N), [w.sol_a, w.sol_b, body.v_pressure,
                                                         s.status, w.p_next]),
                self.kernel(K.ghost_scalars, (B, G),
                            [w.p_next, m.ghost_src, m.ghost_jump, N, s.status])]),
            ("projection", [self.kernel(K.projection, (B, N),
                                        [grid, now, w.p_next, w.u_star, m.rho, w.dt,
                                         m.hydrostatic_gradient, s.status, w.u_proj])]
             + body.projection(self)
             + [ghost_vectors(w.u_proj),
                            self.kernel(KO.divergence, (B, N),
                                        [grid, now.cut, w.u_proj, s.status, w.div_after])]),
            ("move", rest_positions + body.move_body(self)
             + [self.kernel(K.advect_in_box, (B, N),
                            [m.x, w.u_proj, w.u_star, w.dt, walls, reflecting,
                             m.hydrostatic, s.step_count,
                             s.status, w.x_moved, w.u_moved])]
             + body.move_particles(self)
             + [self.kernel(K.ghost_positions, (B, G), [w.x_moved, m.ghost_src, m.ghost_mirror,
                                                       m.ghost_offset, N, s.status]),
                ghost_vectors(w.u_moved),
                self.kernel(K.moved_grid_points, (B, w.samples), [w.x_moved, w.moved_points])]),
            ("remap", [self._hashing(w.moved_hash, w.moved_points_flat)]
             + body.classify_next(self)
             + [self.kernel(remap, (B, N), moved + [after, s.status, w.u_next])]
             + increment + body.after_remap(self)),
            ("diagnostics", self._diagnostics()),
        ]

    def _diagnostics(self) -> list:
        m, B, N, s, w, body = self.model, self.B, self.N, self.state, self.work, self.bodies
        return ([self.kernel(K.step_diagnostics, (B, N),
                             [w.u_next, w.div_before, w.div_after, body.presence_next.active,
                              m.cell_area, m.rho, s.status, w.acc]),
                 self.kernel(K.record_step, B,
                             [w.acc, self.residual, m.h, self.scene.time.max_cfl, self.counters,
                              w.history])]
                + body.record(self)
                + [self.kernel(K.commit_fluid, (B, N), [w.u_next, w.p_next, w.rows, m.grid.nx,
                                                        N, s.status, s.u, s.p]),
                   self.kernel(K.end_step, B, [self.counters])])

    def _hashing(self, grid, points):
        """The action that hashes ``points`` (grouped by creature) into ``grid``."""
        radius, groups = float(self.model.remap_radius), self.work.groups
        return lambda: grid.build(points, radius=radius, groups=groups)

    def _factor(self) -> None:
        self.solver.factor(self.values, self.work.running)

    def _solve(self) -> None:
        self.solver.solve(self.work.rhs, self.work.sol, self.work.running)

    # ---------------------------------------------------------------------------- the step
    def step(self) -> None:
        """Advance every running creature by its own dt: the phases in order (or their graphs,
        after capture_graphs(); the phase timer then sees nothing)."""
        if self.graphs is None:
            self._run(self.phases)
        else:
            for graph, actions in self.graphs:
                if graph is not None:
                    wp.capture_launch(graph)
                else:
                    for action in actions:
                        action()
        self.steps_taken += 1

    def capture_graphs(self, solver: bool = False) -> None:
        """The step's launches captured as CUDA graphs (wp.ScopedCapture) on a CUDA device, to
        be replayed by step(): one graph before the solver's factor and solve, one after, the
        solver's calls run as they are between them (``solver``: captured too, where the
        solver's calls can be: all in one graph). Capturing runs nothing."""
        if not self.device.is_cuda:
            raise ValueError("CUDA graphs need a CUDA device")
        segments, current = [], []
        for name, actions in self.phases:
            if name in ("factor", "solve") and not solver:
                segments += [(False, current), (True, actions)]
                current = []
            else:
                current = current + actions
        graphs = []
        for eager, actions in segments + [(False, current)]:
            if eager or not actions:
                graphs.append((None, actions))
                continue
            with wp.ScopedCapture(device=self.device, force_module_load=True) as capture:
                for action in actions:
                    action()
            graphs.append((capture.graph, actions))
        self.graphs = graphs

    def _run(self, phases) -> None:
        for name, actions in phases:
            with self.timer.phase(name):
                for action in actions:
                    action()

    def advance_to(self, phase: str) -> None:
        """Run this step's phases up to and including the last one called ``phase`` (for
        tests and tools that look inside a step; ``step()`` runs them all)."""
        names = [name for name, _ in self.phases]
        if phase not in names:
            raise ValueError(f"no phase {phase!r}; the phases: {', '.join(dict.fromkeys(names))}")
        last = len(names) - 1 - names[::-1].index(phase)
        self._run(self.phases[: last + 1])

    def checkpoint(self, b: int) -> dict:
        """Creature b's whole state between steps (host copies): with it a batch of one goes on
        exactly as if it had never stopped."""
        out = read_state(self.state, b)
        out["steps_taken"] = np.array(self.steps_taken)
        return out

    def restore(self, b: int, values: dict) -> None:
        """Creature b put back in (part of) a checkpoint's state, and the batch at its step."""
        write_state(self.state, b, values)
        if "steps_taken" in values:
            self.steps_taken = int(values["steps_taken"])

    def progress(self) -> dict:
        """Per creature: status, fault, fault value and steps run (host copies)."""
        s = self.state
        return dict(status=s.status.numpy().copy(), fault=s.fault.numpy().copy(),
                    fault_value=s.fault_value.numpy().copy(),
                    steps=s.step_count.numpy().copy())

    def history_rows_of(self, first: int, last: int) -> np.ndarray:
        """Records of batch steps first .. last - 1 (at most history_rows back), (B, n, F)."""
        if last - first > self.history_rows:
            raise ValueError("records were overwritten before they were read")
        rows = np.arange(first, last) % self.history_rows
        return self.work.history.numpy()[:, rows, :]
