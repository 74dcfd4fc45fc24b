"""A body immersed in the node grid of a FluidSimulation, moving in y (paper sec. 4; DESIGN.md,
step 8): the body's placement (which nodes are water, which operator pairs it cuts), the
conservative wall flux, the implicit body-velocity pressure solve that gives the added mass,
the eqs. 10-12 force, and a time step (MovingBody) with reflection off the body, a remap that
sees no sample through it, and a grid that follows the body. Not built: r_e growth and a
viscous wall stress near the body.

The pressure is linear in the new body velocity V (P = P_a + V P_b): the wall flux that the cut
MPS stencils miss, (u* - W).n ds per wall element with W = w + V e_y, is scattered to the nodes
by the adjoint of the interpolation that carries pressure back to the wall for the force
F = -sum_k P_k n_k ds_k. One factorization, two back-substitutions, then
V = (m V_n / dt + F_a) / (m / dt - F_b), and the added mass is m_a = -dt F_b (it must be > 0).
"""

import time
from dataclasses import dataclass

import numpy as np
import warp as wp
from matplotlib.path import Path as MplPath

from jellywarp.bell import edge_normals, normal_part, polygon_area
from jellywarp.fluid import SimulationError, StepRecord
from jellywarp.kernels import bell as KB
from jellywarp.kernels import fluid as K


class BodyError(SimulationError):
    """The coupling cannot go on (e.g. a non-positive added mass); the message says why."""


class ImmersedBody:
    """A closed contour (body frame, CCW) placed at ``origin + (0, y)`` in ``sim``'s grid."""

    def __init__(self, sim, contour: np.ndarray, origin, margin: float = 0.3,
                 wall_spacing: float = 0.5, capacity: float = 2.0):
        self.sim = sim
        self.body_contour = np.asarray(contour, dtype=np.float64)
        self.origin = np.asarray(origin, dtype=np.float64)
        self.margin = margin * sim.h          # nodes this close to the wall are inactive
        self.area = polygon_area(self.body_contour)
        self.mass = sim.rho * self.area       # neutrally buoyant: its area times rho, per depth
        self.wall_spacing = wall_spacing * sim.h
        # room for as many wall elements as a deforming contour may need
        self.wall_points_count = int(capacity * len(wall_elements(self.body_contour,
                                                                  self.wall_spacing)[0]))
        dev = sim.device
        self.active_ext = wp.full(sim.N + sim.G, 1, dtype=wp.int32, device=dev)
        self.distance = wp.zeros(sim.N, dtype=wp.float64, device=dev)
        width = 48
        m = self.wall_points_count
        self.stencil = wp.zeros((m, width), dtype=wp.int32, device=dev)
        self.psi = wp.zeros((m, width), dtype=wp.float64, device=dev)
        self.stencil_count = wp.zeros(m, dtype=wp.int32, device=dev)
        self.flux = wp.zeros(m, dtype=wp.float64, device=dev)
        self.source = wp.zeros(sim.N, dtype=wp.float64, device=dev)
        self.p_wall = wp.zeros(m, dtype=wp.float64, device=dev)
        self.place(0.0)

    # --------------------------------------------------------------------------- placement
    def place(self, y: float, contour: np.ndarray | None = None) -> None:
        """Put the body at height y [m] (with a new body-frame contour, if given): classify
        nodes, cut the operators, refactor eq. 9."""
        sim, dev = self.sim, self.sim.device
        self.y = y
        if contour is not None:
            self.body_contour = np.asarray(contour, dtype=np.float64)
        world = self.body_contour + self.origin + [0.0, y]
        self.contour = wp.array(world, dtype=wp.vec2d, device=dev)
        # wall elements: each contour edge cut into pieces of at most wall_spacing h
        (self.wall_x, self.wall_n, self.wall_ds, self.wall_edge,
         self.wall_frac) = wall_elements(world, self.wall_spacing)
        vec = dict(dtype=wp.vec2d, device=dev)
        self.wall_xd = wp.array(self.wall_x, **vec)
        self.wall_nd = wp.array(self.wall_n, **vec)
        self.wall_dsd = wp.array(self.wall_ds, dtype=wp.float64, device=dev)

        wp.launch(KB.classify_nodes, sim.N, [sim.x, self.contour, self.margin, sim.active,
                                             self.distance], device=dev)
        wp.copy(self.active_ext, sim.active, count=sim.N)
        sim.find_neighbours()
        # a node farther than this from the contour has no pair through it nor to a margin node
        reach = float(sim.re.numpy().max()) * 1.01 + self.margin
        wp.launch(KB.prune_crossing_pairs, sim.N, [sim.x, self.contour, reach, self.distance,
                                                   self.active_ext, sim.nbr, sim.count],
                  device=dev)
        # n0 and lambda stay those of the uncut lattice (MPS's reference number density): the
        # cut rows are then the interior rows less the pairs through the body, a conservative
        # graph Laplacian whose pair fluxes are consistent with the scattered wall flux.
        wp.launch(KB.wall_stencil, len(self.wall_x),
                  [sim.node_hash.id, sim.grid_points, sim.x, sim.active, sim.N, self.contour,
                   self.wall_xd, self.wall_nd, float(sim.re_base), self.stencil, self.psi,
                   self.stencil_count], device=dev)
        mw = len(self.wall_x)
        if mw > self.wall_points_count:
            raise BodyError(f"the contour needs {mw} wall elements, more than the "
                            f"{self.wall_points_count} allocated: raise ImmersedBody's capacity")
        if self.stencil_count.numpy()[:mw].min() == 0:
            raise BodyError("a wall element sees no water node: the body is too close to a "
                            "wall or thinner than the node spacing")
        t0 = time.perf_counter()
        sim.matrix = sim.assemble_pressure_matrix()
        sim.solver.factor(sim.matrix)
        self.factor_time = time.perf_counter() - t0

    # --------------------------------------------------------------------------- pressure
    def _scatter(self, flux: np.ndarray | None = None) -> np.ndarray:
        """Wall source per node [1/s] of the flux (device array self.flux unless given)."""
        dev = self.sim.device
        if flux is not None:
            wp.copy(self.flux, wp.array(flux, dtype=wp.float64, device=dev), count=len(flux))
        self.source.zero_()
        g = self.sim.grid.spacing
        wp.launch(KB.scatter_wall_flux, len(self.wall_x),
                  [self.stencil, self.psi, self.stencil_count, self.flux, g[0] * g[1],
                   self.source], device=dev)
        return self.source.numpy()

    def pressure_at_wall(self, p: np.ndarray):
        """Carry node pressures p (N,) to the wall elements (self.p_wall); returns p on the
        device, extended over the ghost slots (which no wall stencil reads) with zeros."""
        sim = self.sim
        p_ext = wp.array(np.concatenate([p, np.zeros(sim.G)]), dtype=wp.float64, device=sim.device)
        wp.launch(KB.wall_pressure, len(self.wall_x), [self.stencil, self.psi,
                                                        self.stencil_count, p_ext, self.p_wall],
                  device=sim.device)
        return p_ext

    def _wall_force(self, p: np.ndarray) -> float:
        """y force on the body [N/m] of node pressures p: -sum_k P_k n_k,y ds_k."""
        self.pressure_at_wall(p)
        p_wall = self.p_wall.numpy()[: len(self.wall_x)]
        return float(-np.sum(p_wall * self.wall_n[:, 1] * self.wall_ds))

    def implicit_pressure(self, u_star, deform_velocity: np.ndarray, v_old: float, dt: float):
        """Solve eq. 9 with the wall flux, implicit in the body velocity.

        ``u_star``: the predicted velocity (device, ghosts filled); ``deform_velocity`` (Mw, 2):
        the wall's own velocity in the body frame at the wall elements. Returns
        (V_new, P (N,), added_mass, residual)."""
        sim = self.sim
        act = sim.active.numpy().astype(bool)
        wp.launch(KB.wall_flux, len(self.wall_x),
                  [self.stencil, self.psi, self.stencil_count, u_star,
                   wp.array(deform_velocity, dtype=wp.vec2d, device=sim.device), self.wall_nd,
                   self.wall_dsd, self.flux], device=sim.device)
        source_a = self._scatter().copy()
        source_b = self._scatter(-self.wall_n[:, 1] * self.wall_ds).copy()   # flux of W = e_y
        wp.launch(K.pressure_rhs, sim.N, [sim.x, sim.re, sim.nbr, sim.count, sim.n0, u_star,
                                          sim.rho / dt, sim.div_before, sim.rhs],
                  device=sim.device)
        rhs_a = np.where(act, sim.rhs.numpy() + sim.rho / dt * source_a, 0.0)
        rhs_b = np.where(act, sim.rho / dt * source_b, 0.0)
        from jellywarp.solvers import relative_residual
        sol_a = sim.solver.solve(np.append(rhs_a, 0.0))
        sol_b = sim.solver.solve(np.append(rhs_b, 0.0))
        residual = max(relative_residual(sim.matrix, sol_a, np.append(rhs_a, 0.0)),
                       relative_residual(sim.matrix, sol_b, np.append(rhs_b, 0.0)))
        self.last_pressure_a, self.last_pressure_b = sol_a[: sim.N], sol_b[: sim.N]
        f_a, f_b = self._wall_force(sol_a[: sim.N]), self._wall_force(sol_b[: sim.N])
        added_mass = -dt * f_b
        if not added_mass > 0:
            raise BodyError(f"the added mass came out {added_mass:.4g} kg/m (it must be "
                            "positive): the wall flux and the force are not consistent")
        v_new = (self.mass * v_old / dt + f_a) / (self.mass / dt - f_b)
        return v_new, sol_a[: sim.N] + v_new * sol_b[: sim.N], added_mass, residual


def wall_elements(contour: np.ndarray, spacing: float):
    """Each edge of the closed contour cut into equal pieces no longer than ``spacing`` [m]:
    midpoints (Mw, 2), outward unit normals (Mw, 2), lengths (Mw,), and for each piece its edge
    and its fraction along it (to interpolate node velocities). The pieces lie exactly on the
    contour, so their count depends on its shape only (not on where it sits)."""
    edge = np.roll(contour, -1, axis=0) - contour
    length = np.linalg.norm(edge, axis=1)
    pieces = np.maximum(1, np.ceil(length / spacing - 1e-9).astype(int))
    k = np.repeat(np.arange(len(contour)), pieces)
    j = np.concatenate([np.arange(p) for p in pieces])
    frac = (j + 0.5) / pieces[k]
    mid = contour[k] + frac[:, None] * edge[k]
    return mid, edge_normals(contour)[k], length[k] / pieces[k], k, frac


def edge_velocity(now: np.ndarray, later: np.ndarray, dt: float, edge: np.ndarray,
                  frac: np.ndarray) -> np.ndarray:
    """Velocity [m/s] of points at ``frac`` along contour edges ``edge``, from the contour's
    node positions now and dt later (the deformation velocity of wall elements)."""
    v = (later - now) / dt
    f = frac[:, None]
    return (1 - f) * v[edge] + f * v[(edge + 1) % len(v)]


def circle(radius: float, n: int) -> np.ndarray:
    """A CCW polygon of n vertices on a circle of ``radius`` [m] about the origin."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return radius * np.stack([np.cos(t), np.sin(t)], axis=1)


def confinement_factor(radius: float, box: float) -> float:
    """Added mass of a cylinder centred in a square box over rho pi R^2, estimated as that of a
    circular container of the same area (b = box / sqrt(pi)): (b^2 + R^2) / (b^2 - R^2). The
    inscribed (b = box/2) and circumscribed (b = box/sqrt 2) circles bound it."""
    b2 = box * box / np.pi
    return (b2 + radius**2) / (b2 - radius**2)


@dataclass
class BellStepRecord(StepRecord):
    """A fluid step's record plus the body's: place and velocity [m, m/s] (y of the world,
    the grid's following included), added mass [kg/m], bending energy (sec. 5), the eqs. 10-12
    pressure and viscous forces and the wall pressure force that drives the implicit update
    [N/m], the number of particles reflected off it and the number that still ended the step
    inside it (must be zero)."""
    body_y: float = 0.0
    body_v: float = 0.0
    added_mass: float = 0.0
    bending_energy: float = 0.0
    force_wall: float = 0.0
    force_paper_pressure: float = 0.0
    force_paper_viscous: float = 0.0
    inside: int = 0
    reflected: int = 0

    @property
    def energy_loss(self) -> float:
        """The paper's energy loss E^l: the water's kinetic energy [J/m]."""
        return self.kinetic_energy


class MovingBody:
    """One time step of water and a body that translates in y and may deform (sec. 4 and 6).

    ``shape(t)`` gives the body-frame contour (M, 2) at time t, with M fixed; a rigid body
    passes a constant. In order: place the body (nodes, cut operators, factorisation); viscous
    predictor; eq. 9 with the wall flux, implicit in the body velocity; projection; the
    particles' move, reflected off the body at its new place; remap with the wall elements as
    samples of the wall velocity (no-slip) and nothing seen through the body; nodes under the
    body take its velocity. With ``follow`` the grid follows the body by whole rows
    (recentre), so the body can swim farther than the box is long.

    ``drive = "implicit"`` moves the body with the wall pressure force solved implicitly in its
    velocity; ``"paper"`` with the eqs. 10-12 force of the explicit pressure (the wall moving
    at the old velocity), V_new = V + dt F / m. Both forces are computed and recorded every
    step. ``bending_energy(t)``, if given, is recorded too. Not built: r_e growth near the
    body, a viscous wall stress (no-slip comes from the remap's wall samples alone).
    """

    PHASES = ("placement", "factor", "predictor", "pressure", "move", "remap", "diagnostics")

    def __init__(self, sim, shape, origin, v0: float = 0.0, follow: bool = False,
                 drive: str = "implicit", sound_speed: float = 1.0, bending_energy=None,
                 **body_options):
        if drive not in ("implicit", "paper"):
            raise ValueError(f"drive = {drive!r}: expected implicit or paper")
        self.sim, self.shape, self.follow, self.drive = sim, shape, follow, drive
        self.sound_speed = sound_speed
        self.bending_energy = bending_energy or (lambda t: 0.0)
        self.body = ImmersedBody(sim, shape(0.0), origin, **body_options)
        self.y, self.v = 0.0, v0
        self.domain_shift = 0.0   # how far the grid has been moved along y to follow [m]
        self.mass = self.body.mass
        n = sim.N + sim.G + self.body.wall_points_count
        m = self.body.wall_points_count
        dev = sim.device
        self.x_moved = wp.zeros(n, dtype=wp.vec2d, device=dev)
        self.u_moved = wp.zeros(n, dtype=wp.vec2d, device=dev)
        self.points = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.active_new = wp.zeros(sim.N, dtype=wp.int32, device=dev)
        self.distance_new = wp.zeros(sim.N, dtype=wp.float64, device=dev)
        self.f_press = wp.zeros(m, dtype=wp.vec2d, device=dev)
        self.f_vis = wp.zeros(m, dtype=wp.vec2d, device=dev)
        self.reflected = wp.zeros(1, dtype=wp.int32, device=dev)
        self.timings = dict.fromkeys(self.PHASES, 0.0)
        self.last_added_mass = float("nan")

    def world_contour(self, t: float | None = None) -> np.ndarray:
        """The contour at time t (default now) in world coordinates [m], following included."""
        t = self.sim.time if t is None else t
        return self.shape(t) + self.body.origin + [0.0, self.y + self.domain_shift]

    def paper_force(self, p: np.ndarray, u, wall_velocity: np.ndarray) -> tuple[float, float]:
        """y components of the eqs. 10-12 pressure and viscous forces on the body [N/m], for
        node pressures p (N,), node velocities u (device, N + G) and the wall elements'
        velocity (Mw, 2) [m/s]."""
        sim, b = self.sim, self.body
        mw = len(b.wall_x)
        p_ext = b.pressure_at_wall(p)
        wp.launch(KB.paper_wall_force, mw,
                  [b.stencil, b.stencil_count, sim.x, u, p_ext, b.wall_xd, b.wall_nd,
                   wp.array(wall_velocity, dtype=wp.vec2d, device=sim.device), b.p_wall,
                   b.wall_dsd, float(sim.re_base), sim.h, sim.rho, self.sound_speed,
                   self.f_press, self.f_vis], device=sim.device)
        return (float(self.f_press.numpy()[:mw, 1].sum()),
                float(self.f_vis.numpy()[:mw, 1].sum()))

    def recentre(self) -> int:
        """Follow the body: once it has moved a whole row or more along y, move the node grid
        (and the box with it) by those rows. The rows behind leave with the wake, the rows
        ahead enter at rest; the water keeps its velocity at the same place in the world.
        Returns the number of rows moved."""
        sim = self.sim
        h = sim.grid.spacing[1]
        rows = int(np.floor(self.y / h)) if self.y > 0 else int(np.ceil(self.y / h))
        if rows == 0:
            return 0
        nx, ny = sim.grid.nx, sim.grid.ny

        def shifted(values):   # node values (N, ...) moved by the rows, zero where they enter
            v = values.reshape((ny, nx) + values.shape[1:])
            out = np.zeros_like(v)
            if rows > 0:
                out[: ny - rows] = v[rows:]
            else:
                out[-rows:] = v[: ny + rows]
            return out.reshape(values.shape)

        u = shifted(sim.velocity())
        sim.u.assign(np.concatenate([u, np.zeros((sim.G, 2))]))
        sim.p.assign(np.concatenate([shifted(sim.pressure()), np.zeros(sim.G)]))
        active = sim.active.numpy()
        active[: sim.N] = shifted(active[: sim.N])
        active[: sim.N][shifted(np.ones(sim.N, dtype=np.int32)) == 0] = 1   # rows ahead: water
        sim.active.assign(active)
        self.y -= rows * h
        self.domain_shift += rows * h
        return rows

    def _tick(self, phase: str, t: float) -> float:
        if self.sim.profile:
            wp.synchronize_device(self.sim.device)
        now = time.perf_counter()
        self.timings[phase] += now - t
        return now

    def step(self) -> BellStepRecord:
        sim, b, dev = self.sim, self.body, self.sim.device
        dt, t, N, G = sim.dt, sim.time, sim.N, sim.G
        clock = time.perf_counter()
        now, later, after = self.shape(t), self.shape(t + dt), self.shape(t + 2 * dt)
        b.place(self.y, now)
        w = normal_part(edge_velocity(now, later, dt, b.wall_edge, b.wall_frac), b.wall_n)
        clock = self._tick("placement", clock)
        self.timings["placement"] -= b.factor_time
        self.timings["factor"] += b.factor_time
        x = sim.x
        ghost_vec = [sim.ghost_src, sim.ghost_scale, sim.ghost_shift, N]
        sim.predict()
        clock = self._tick("predictor", clock)
        v_old = self.v
        v_implicit, p, self.last_added_mass, residual = b.implicit_pressure(sim.u_star, w, v_old,
                                                                             dt)
        force_wall = self.mass * (v_implicit - v_old) / dt
        if self.drive == "paper":
            p = b.last_pressure_a + v_old * b.last_pressure_b   # the wall at the old velocity
        clock = self._tick("pressure", clock)
        sim.project(p)
        wall_now = w + [0.0, v_implicit if self.drive == "implicit" else v_old]
        f_press, f_vis = self.paper_force(p, sim.u_proj, wall_now)
        v_new = v_implicit if self.drive == "implicit" else v_old + dt * (f_press + f_vis) / self.mass
        # the particles move; the body moves; collisions; ghosts of the moved particles
        sim.advect(self.x_moved, self.u_moved)
        wp.launch(KB.hide_inactive, N, [sim.active, self.x_moved], device=dev)
        self.y += dt * v_new
        self.v = v_new
        world_np = later + b.origin + [0.0, self.y]
        world = wp.array(world_np, dtype=wp.vec2d, device=dev)
        wall_v = wp.vec2d(0.0, v_new)
        # each edge's velocity: its midpoint's normal deformation velocity and the bell's
        mid = np.full(len(later), 0.5)
        edge_v = normal_part(edge_velocity(later, after, dt, np.arange(len(later)), mid),
                             edge_normals(world_np)) + [0.0, v_new]
        self.reflected.zero_()
        wp.launch(KB.reflect_off_contour, N, [self.x_moved, self.u_moved, world,
                                               wp.array(edge_v, dtype=wp.vec2d, device=dev),
                                               self.reflected], device=dev)
        wp.launch(K.ghost_positions, G, [self.x_moved, sim.ghost_src, sim.ghost_mirror,
                                         sim.ghost_offset, N], device=dev)
        wp.launch(K.ghost_vectors, G, [self.u_moved] + ghost_vec, device=dev)
        clock = self._tick("move", clock)
        # wall elements at the new place are samples of the wall velocity (no-slip)
        wx, wn, _, wk, wf = wall_elements(world_np, b.wall_spacing)
        vel = normal_part(edge_velocity(later, after, dt, wk, wf), wn)
        vel += [0.0, v_new]
        total = N + G + len(wx)
        if total > self.x_moved.shape[0]:
            raise BodyError("too many wall elements for the allocated samples")
        wp.copy(self.x_moved, wp.array(wx, dtype=wp.vec2d, device=dev), dest_offset=N + G,
                count=len(wx))
        wp.copy(self.u_moved, wp.array(vel, dtype=wp.vec2d, device=dev), dest_offset=N + G,
                count=len(wx))
        wp.launch(K.to_grid_points, total, [self.x_moved, self.points], device=dev)
        sim.moved_hash.build(self.points[:total], radius=float(sim.remap_radius))
        wp.launch(KB.classify_nodes, N, [x, world, b.margin, self.active_new,
                                         self.distance_new], device=dev)
        near = (self.distance_new.numpy() < sim.remap_radius * 1.01 + b.margin).astype(np.int32)
        sim.near.assign(near)
        remap = K.remap_mls2 if sim.scene.method.remap == "mls2" else K.remap_shepard
        wp.launch(remap, N, [sim.moved_hash.id, self.x_moved, self.u_moved, x, sim.remap_radius,
                             world, sim.near, sim.u], device=dev)
        wp.launch(KB.set_inactive_velocity, N, [self.active_new, wall_v, sim.u], device=dev)
        wp.copy(sim.active, self.active_new, count=N)   # frames show where the bell is now
        clock = self._tick("remap", clock)
        # diagnostics: the water's energy and speed, divergences; no particle inside the body
        moved = self.x_moved.numpy()[:N]
        inside = int(MplPath(world_np).contains_points(moved).sum())
        sim.diag.zero_()
        g = sim.grid
        wp.launch(K.step_diagnostics, N, [sim.u, sim.div_before, sim.div_after, self.active_new,
                                          g.spacing[0] * g.spacing[1], sim.rho, sim.diag],
                  device=dev)
        ke, umax, div0, div1 = sim.diag.numpy()
        sim.time += dt
        sim.step_index += 1
        if self.follow:
            self.recentre()
        self._tick("diagnostics", clock)
        record = BellStepRecord(
            sim.step_index, sim.time, dt, residual, float(ke), float(umax), float(div0),
            float(div1), body_y=self.y + self.domain_shift, body_v=self.v,
            added_mass=self.last_added_mass, bending_energy=self.bending_energy(sim.time),
            force_wall=force_wall, force_paper_pressure=f_press, force_paper_viscous=f_vis,
            inside=inside, reflected=int(self.reflected.numpy()[0]))
        sim.check(record)
        if not np.isfinite(record.body_v):
            raise SimulationError(f"step {record.step}, t = {record.time:.6g} s: the bell's "
                                  f"velocity is {record.body_v}")
        return record
