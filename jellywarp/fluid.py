"""The particle-gridless hybrid fluid (paper sec. 4 and 6; DESIGN.md, "The step", items 2-7).

One step, in order (``FluidSimulation.step``):

1. viscous predictor on the nodes: u* = u + dt (nu <lap u> + f)                   (eq. 5)
2. pressure Poisson on the nodes: <lap P> = rho/dt <div u*>                         (eqs. 5, 7, 9)
3. projection: u** = u* - dt/rho <grad P>                                          (eqs. 4, 8)
4. Lagrangian move of the particles by dt u**, walls reflecting, periodic sides wrapping
5. Eulerian phase: u** of the moved particles remapped onto the fixed nodes (mls2 or shepard)

The pressure lives on the fixed node grid, so the matrix of eq. 9 does not change from step to
step while the set of nodes does not: it is assembled on the device once, factored once, and
each step is a back-substitution. A domain with no open boundary leaves eq. 9 singular (P is
defined up to a constant): the level is pinned by bordering the matrix with a row and column of
a constant c (c = mean |diagonal|), i.e. the constraint sum(P) = 0 with a Lagrange multiplier
that also absorbs the part of the right side the Neumann problem cannot satisfy.
"""

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import warp as wp
import warp.sparse as wps

from jellywarp.domain import NodeGrid
from jellywarp.kernels import fluid as K
from jellywarp.scene import Scene, ghost_layers, time_step
from jellywarp.solvers import make_solver, relative_residual


class SimulationError(RuntimeError):
    """The run cannot go on (NaN, CFL past its limit, ...); the message names step, time, quantity."""


@dataclass
class StepRecord:
    step: int
    time: float
    dt: float
    solver_residual: float
    kinetic_energy: float
    max_speed: float
    max_divergence_before: float
    max_divergence: float


def node_grid(scene: Scene) -> NodeGrid:
    d = scene.domain
    lo = d.origin
    hi = (lo[0] + d.size[0], lo[1] + d.size[1])
    walls = {s: getattr(d, f"{s}_velocity") for s in ("left", "right", "bottom", "top")}
    return NodeGrid(d.resolution[0], d.resolution[1], lo, hi, d.periodic, walls)


def lattice_neighbour_count(radius: float) -> int:
    """Lattice points (unit spacing) within ``radius`` of a node, the node itself excluded."""
    k = int(math.ceil(radius))
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    r = np.hypot(i, j)
    return int(np.count_nonzero((r < radius) & (r > 0)))


def initial_velocity(scene: Scene, x: np.ndarray) -> np.ndarray:
    """(N, 2) initial node velocities [m/s]."""
    if scene.initial.velocity == "taylor_green":
        from jellywarp.reference import taylor_green_velocity
        return taylor_green_velocity(x, 0.0, scene)
    u = np.zeros_like(x)
    if scene.initial.velocity == "uniform":
        u[:, 0] = scene.initial.amplitude
    return u


class FluidSimulation:
    """The fluid of one scene on one Warp device: static model, state arrays, ``step()``."""

    def __init__(self, scene: Scene, device: str = "cpu", profile: bool = False):
        self.scene = scene
        self.device = wp.get_device(device)
        self.profile = profile
        self.timings = {"neighbours": 0.0, "assembly": 0.0, "solve": 0.0, "rest": 0.0}
        self.setup_timings = {}
        self.solver = make_solver(scene.solver.name)  # a missing backend stops before any work
        t0 = time.perf_counter()
        m, f = scene.method, scene.fluid
        self.grid = node_grid(scene)
        self.h = min(self.grid.spacing)
        self.rho, self.nu = f.density, f.viscosity
        self.force = wp.vec2d(*f.body_force)
        self.re_base = m.effective_radius * self.h
        self.re_max = m.max_radius_ratio * self.re_base
        self.remap_radius = m.remap_radius * self.h
        self.neighbour_target = lattice_neighbour_count(m.effective_radius)
        layers = ghost_layers(m)
        ghosts = self.grid.ghosts(layers)
        self.N, self.G = self.grid.num_nodes, len(ghosts.src)
        N, NG, dev = self.N, self.N + len(ghosts.src), self.device

        nodes = self.grid.node_positions()
        x_ext = np.concatenate([nodes, ghosts.mirror * nodes[ghosts.src] + ghosts.offset])
        vec = dict(dtype=wp.vec2d, device=dev)
        self.x = wp.array(x_ext, **vec)
        self.ghost_src = wp.array(ghosts.src, dtype=wp.int32, device=dev)
        self.ghost_mirror = wp.array(ghosts.mirror, **vec)
        self.ghost_offset = wp.array(ghosts.offset, **vec)
        self.ghost_scale = wp.array(ghosts.scale, **vec)
        self.ghost_shift = wp.array(ghosts.shift, **vec)
        self.column = wp.array(np.concatenate([np.arange(N), ghosts.src]).astype(np.int32),
                               dtype=wp.int32, device=dev)

        # State: node velocity u (ghosts included), pressure p, and the step's work arrays.
        self.u = wp.zeros(NG, **vec)
        self.u.assign(np.concatenate([initial_velocity(scene, nodes), np.zeros((self.G, 2))]))
        self.u_star = wp.zeros(NG, **vec)
        self.u_proj = wp.zeros(NG, **vec)
        self.x_moved = wp.zeros(NG, **vec)
        self.u_moved = wp.zeros(NG, **vec)
        self.p = wp.zeros(NG, dtype=wp.float64, device=dev)
        self.div_before = wp.zeros(N, dtype=wp.float64, device=dev)
        self.div_after = wp.zeros(N, dtype=wp.float64, device=dev)
        self.rhs = wp.zeros(N, dtype=wp.float64, device=dev)
        self.active = wp.full(N, 1, dtype=wp.int32, device=dev)
        self.near = wp.zeros(N, dtype=wp.int32, device=dev)          # nodes that check a body
        self.no_contour = wp.zeros(0, dtype=wp.vec2d, device=dev)
        self.diag = wp.zeros(4, dtype=wp.float64, device=dev)
        pinned = dev.is_cuda
        self.p_host = wp.zeros(N, dtype=wp.float64, device="cpu", pinned=pinned)
        self.grid_points = wp.zeros(NG, dtype=wp.vec3, device=dev)
        self.moved_points = wp.zeros(NG, dtype=wp.vec3, device=dev)
        dims = tuple(max(8, min(256, n + 2 * layers)) for n in (self.grid.nx, self.grid.ny)) + (1,)
        self.node_hash = wp.HashGrid(*dims, device=dev)
        self.moved_hash = wp.HashGrid(*dims, device=dev)

        self._build_operators()
        self.setup_timings["operators"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        self.matrix = self.assemble_pressure_matrix()
        self.setup_timings["assembly"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        self.solver.factor(self.matrix)
        self.setup_timings["factor"] = time.perf_counter() - t2
        self.time = 0.0
        self.step_index = 0
        # a bell scene's step comes from its stroke (swim.swim_time_step, set by the Swimmer)
        self.dt = time_step(scene) if scene.bell is None else float("nan")

    # ---------------------------------------------------------------------------- set-up
    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.device)

    def _build_operators(self):
        """Neighbour lists, r_e, n^0 and lambda of every node (fixed while the grid is)."""
        N, dev = self.N, self.device
        self._launch(K.to_grid_points, self.N + self.G, [self.x, self.grid_points])
        self.node_hash.build(self.grid_points, radius=float(self.re_base))
        self.re = wp.zeros(N, dtype=wp.float64, device=dev)
        self._launch(K.effective_radius, N, [self.node_hash.id, self.grid_points, self.x,
                                             self.re_base, self.re_max,
                                             float(self.neighbour_target), self.re])
        width = int(math.pi * (self.re_max / self.h) ** 2 * 1.3) + 8
        self.nbr = wp.zeros((N, width), dtype=wp.int32, device=dev)
        self.count = wp.zeros(N, dtype=wp.int32, device=dev)
        self.find_neighbours()
        self.n0 = wp.zeros(N, dtype=wp.float64, device=dev)
        self._launch(K.number_density, N, [self.x, self.re, self.nbr, self.count, self.n0])
        self.lam = wp.zeros(N, dtype=wp.float64, device=dev)
        continuum = int(self.scene.method.laplacian_lambda == "continuum")
        self._launch(K.laplacian_lambda, N, [self.x, self.re, self.nbr, self.count, continuum,
                                             self.lam])

    def find_neighbours(self) -> None:
        """(Re)build every node's neighbour list within its r_e from the fixed node hash grid."""
        overflow = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._launch(K.find_neighbours, self.N, [self.node_hash.id, self.grid_points, self.x,
                                                 self.re, self.nbr, self.count, overflow])
        if overflow.numpy()[0]:
            raise RuntimeError(f"neighbour lists overflowed ({overflow.numpy()[0]} pairs lost)")

    def assemble_pressure_matrix(self) -> sp.csr_matrix:
        """Eq. 9's left side assembled on the device, bordered to pin the level; CSR on the host.

        Inactive nodes (under a body) keep P = 0 through an identity row and stay out of the
        level constraint."""
        N, width, dev = self.N, self.nbr.shape[1], self.device
        slots = N * (width + 1)
        rows = wp.zeros(slots, dtype=wp.int32, device=dev)
        cols = wp.zeros(slots, dtype=wp.int32, device=dev)
        vals = wp.zeros(slots, dtype=wp.float64, device=dev)
        self._launch(K.pressure_matrix, N, [self.x, self.re, self.nbr, self.count, self.n0,
                                            self.lam, self.column, rows, cols, vals])
        bsr = wps.bsr_from_triplets(N, N, rows, cols, vals, prune_numerical_zeros=True)
        nnz = bsr.nnz_sync()
        lap = sp.csr_matrix((bsr.values.numpy()[:nnz], bsr.columns.numpy()[:nnz],
                             bsr.offsets.numpy()), shape=(N, N))
        self.laplacian_matrix = lap
        active = self.active.numpy().astype(np.float64)
        # Border: [[L, c a], [c a^T, 0]], a the active mask, c of the order of L's diagonal for
        # a balanced pivot.
        c = float(np.mean(np.abs(lap.diagonal()[active > 0])))
        border = sp.csr_matrix(c * active[None, :])
        return sp.bmat([[lap + sp.diags(1.0 - active), border.T], [border, None]], format="csr")

    # ---------------------------------------------------------------------------- the step
    def _tick(self, phase, t):
        if self.profile:
            wp.synchronize_device(self.device)
        now = time.perf_counter()
        self.timings[phase] += now - t
        return now

    def predict(self) -> None:
        """Step 1, the viscous predictor: u* = u + dt (nu <lap u> + f), ghosts filled."""
        N, G = self.N, self.G
        ghost_vec = [self.ghost_src, self.ghost_scale, self.ghost_shift, N]
        self._launch(K.ghost_vectors, G, [self.u] + ghost_vec)
        self._launch(K.viscous_predictor, N, [self.x, self.re, self.nbr, self.count, self.n0,
                                              self.lam, self.u, self.nu, self.force, self.dt,
                                              self.u_star])
        self._launch(K.ghost_vectors, G, [self.u_star] + ghost_vec)

    def project(self, pressure: np.ndarray) -> None:
        """Step 3, eq. 8: u** = u* - dt/rho <grad P> for node pressures (N,), and div u**."""
        N, G = self.N, self.G
        self.p_host.numpy()[:] = pressure
        wp.copy(self.p, self.p_host, count=N)
        self._launch(K.ghost_scalars, G, [self.p, self.ghost_src, N])
        self._launch(K.projection, N, [self.x, self.re, self.nbr, self.count, self.n0, self.p,
                                       self.u_star, self.dt / self.rho, self.u_proj])
        self._launch(K.ghost_vectors, G, [self.u_proj, self.ghost_src, self.ghost_scale,
                                          self.ghost_shift, N])
        self._launch(K.divergence, N, [self.x, self.re, self.nbr, self.count, self.n0,
                                       self.u_proj, self.div_after])

    def advect(self, x_moved, u_moved) -> None:
        """Step 4: the real particles moved by dt u**, reflected at the box walls."""
        g = self.grid
        self._launch(K.advect_in_box, self.N, [self.x, self.u_proj, self.dt, wp.vec2d(*g.lo),
                                               wp.vec2d(*g.hi), int(g.periodic[0]),
                                               int(g.periodic[1]), x_moved, u_moved])

    def step(self) -> StepRecord:
        N, G, NG, dt = self.N, self.G, self.N + self.G, self.dt
        x, re, nbr, count, n0 = self.x, self.re, self.nbr, self.count, self.n0
        ghost_vec = [self.ghost_src, self.ghost_scale, self.ghost_shift, N]
        t = time.perf_counter()
        # 1. viscous predictor
        self.predict()
        t = self._tick("rest", t)
        # 2. pressure Poisson, eq. 9
        self._launch(K.pressure_rhs, N, [x, re, nbr, count, n0, self.u_star, self.rho / dt,
                                         self.div_before, self.rhs])
        rhs = np.append(self.rhs.numpy(), 0.0)
        t = self._tick("assembly", t)
        sol = self.solver.solve(rhs)
        residual = relative_residual(self.matrix, sol, rhs)
        t = self._tick("solve", t)
        # 3. projection, eq. 8
        self.project(sol[:N])
        # 4. Lagrangian move
        self.advect(self.x_moved, self.u_moved)
        self._launch(K.ghost_positions, G, [self.x_moved, self.ghost_src, self.ghost_mirror,
                                            self.ghost_offset, N])
        self._launch(K.ghost_vectors, G, [self.u_moved] + ghost_vec)
        self._launch(K.to_grid_points, NG, [self.x_moved, self.moved_points])
        t = self._tick("rest", t)
        self.moved_hash.build(self.moved_points, radius=float(self.remap_radius))
        t = self._tick("neighbours", t)
        # 5. Eulerian phase
        remap = K.remap_mls2 if self.scene.method.remap == "mls2" else K.remap_shepard
        self._launch(remap, N, [self.moved_hash.id, self.x_moved, self.u_moved, x,
                                self.remap_radius, self.no_contour, self.near, self.u])
        # diagnostics
        self.diag.zero_()
        g = self.grid
        self._launch(K.step_diagnostics, N, [self.u, self.div_before, self.div_after, self.active,
                                             g.spacing[0] * g.spacing[1], self.rho, self.diag])
        ke, umax, div0, div1 = self.diag.numpy()
        t = self._tick("rest", t)

        self.step_index += 1
        self.time += dt
        record = StepRecord(self.step_index, self.time, dt, residual, float(ke), float(umax),
                            float(div0), float(div1))
        self.check(record)
        return record

    def check(self, r: StepRecord) -> None:
        """Stop the run (SimulationError) on a NaN or a CFL number past time.max_cfl."""
        where = f"step {r.step}, t = {r.time:.6g} s"
        for name in ("kinetic_energy", "max_speed", "max_divergence", "solver_residual"):
            if not math.isfinite(getattr(r, name)):
                raise SimulationError(f"{where}: {name} is {getattr(r, name)}")
        cfl = r.max_speed * r.dt / self.h
        if cfl > self.scene.time.max_cfl:
            raise SimulationError(f"{where}: CFL number {cfl:.3g} (max |u| = {r.max_speed:.4g} "
                                  f"m/s) exceeds time.max_cfl = {self.scene.time.max_cfl}")

    # ---------------------------------------------------------------------------- read-back
    def nodes(self) -> np.ndarray:
        return self.x.numpy()[: self.N]

    def velocity(self) -> np.ndarray:
        return self.u.numpy()[: self.N]

    def pressure(self) -> np.ndarray:
        return self.p.numpy()[: self.N]

    def active_nodes(self) -> np.ndarray:
        return self.active.numpy().astype(bool)
