"""Warp kernels of the particle-gridless hybrid fluid (paper sec. 4 and 6; Yoon, Koshizuka & Oka
1999).

Conventions
-----------
* 2D, SI units. Positions and fields are float64 (``wp.vec2d``, ``wp.float64``); the hash grids
  alone work on float32 ``vec3`` copies at z = 0, and every candidate they return is checked
  against the exact float64 distance.
* A batch of B creatures shares one node grid. The point set of the grid is ``N`` real nodes
  followed by ``G`` ghost points (mirror images across a no-slip wall, or periodic images).
  Ghost ``g`` (slot ``N + g``) copies real point ``src[g]``: position ``x_g = M x_src + c``
  (``M = diag(mirror)``), velocity ``u_g = a * u_src + b`` (componentwise), pressure
  ``p_g = p_src + jump_g`` (the hydrostatic jump across a wall, none without a body force
  along a walled axis). Node fields are 2D arrays ``[b, i]`` of B rows; step kernels are launched
  with ``dim = (B, N)`` (or ``(B, G)``) and return at once for a creature whose ``status`` is
  not ``RUNNING`` (finished or stopped: frozen).
* Neighbour lists are the uncut fixed-width rows ``nbr[i, k]``, ``k < count[i]``, of point
  indices (real or ghost) within the effective radius ``r_e[i]`` of real node ``i``, the node
  itself excluded, shared by the batch. A body cuts pairs per creature: ``cut[b, i, k] = 1``
  leaves pair k of node i out of every operator. A fluid-only batch passes an empty Presence
  (kernels.structs): nothing of a body is allocated.
* Every operator of node ``i`` uses its own ``r_e[i]`` (gather form), which is why the pressure
  matrix is unsymmetric once ``r_e`` varies (sec. 4).

This file holds the step's kernels of the water (ghosts, eqs. 5, 9, 8, the move, the record);
the operators are in kernels/operators.py, the remap in kernels/remap.py, the constants and the
record layout in kernels/layout.py, the structs in kernels/structs.py.
"""

import warp as wp

from .layout import (ACC_DIV_AFTER, ACC_DIV_BEFORE, ACC_KINETIC, ACC_MAX_SPEED, DIM, DONE,
                     FAILED, FAULT_CFL, FAULT_DIVERGENCE, FAULT_KINETIC, FAULT_NONE,
                     FAULT_RESIDUAL, FAULT_SPEED, FLUID_MODULE, H_DT, H_KINETIC_ENERGY,
                     H_MAX_DIVERGENCE, H_MAX_DIVERGENCE_BEFORE, H_MAX_SPEED, H_SOLVER_RESIDUAL,
                     H_TIME, HALF, ONE, RUNNING, TWO, ZERO, carried_velocity)
from .operators import (cut_hydrostatic_gradient, cut_hydrostatic_laplacian, divergence_at,
                        ghost_jump_laplacian, gradient_at, is_active, laplacian_at, pair_kept,
                        weight)
from .structs import BoxWalls, Grid, Pattern, Presence, Progress


# --------------------------------------------------------------------------------------------
# Point conversions, ghosts
# --------------------------------------------------------------------------------------------
@wp.kernel(module=FLUID_MODULE)
def to_grid_points(x: wp.array(dtype=wp.vec2d), out: wp.array(dtype=wp.vec3)):
    """float64 positions [m] -> float32 vec3 at z = 0 for ``wp.HashGrid``."""
    i = wp.tid()
    out[i] = wp.vec3(wp.float32(x[i][0]), wp.float32(x[i][1]), 0.0)


@wp.kernel(module=FLUID_MODULE)
def moved_grid_points(x: wp.array2d(dtype=wp.vec2d), out: wp.array2d(dtype=wp.vec3)):
    """The moved particles of every creature [m] -> float32 vec3 at z = 0 for the grouped hash
    grid (the creature index is the point's group, so the creatures overlap in space)."""
    b, j = wp.tid()
    p = x[b, j]
    out[b, j] = wp.vec3(wp.float32(p[0]), wp.float32(p[1]), 0.0)


@wp.kernel(module=FLUID_MODULE)
def ghost_positions(x: wp.array2d(dtype=wp.vec2d), src: wp.array(dtype=wp.int32),
                    mirror: wp.array(dtype=wp.vec2d), offset: wp.array(dtype=wp.vec2d),
                    num_real: int, status: wp.array(dtype=wp.int32)):
    """Ghost positions [m]: x[b, N+g] = mirror[g] * x[b, src[g]] + offset[g] (componentwise)."""
    b, g = wp.tid()
    if status[b] != RUNNING:
        return
    p = x[b, src[g]]
    m = mirror[g]
    x[b, num_real + g] = wp.vec2d(m[0] * p[0], m[1] * p[1]) + offset[g]


@wp.kernel(module=FLUID_MODULE)
def ghost_vectors(u: wp.array2d(dtype=wp.vec2d), src: wp.array(dtype=wp.int32),
                  scale: wp.array(dtype=wp.vec2d), shift: wp.array(dtype=wp.vec2d),
                  num_real: int, status: wp.array(dtype=wp.int32)):
    """Ghost velocities [m/s]: u[b, N+g] = scale[g] * u[b, src[g]] + shift[g] (no-slip:
    -u + 2 U_wall)."""
    b, g = wp.tid()
    if status[b] != RUNNING:
        return
    v = u[b, src[g]]
    a = scale[g]
    u[b, num_real + g] = wp.vec2d(a[0] * v[0], a[1] * v[1]) + shift[g]


@wp.kernel(module=FLUID_MODULE)
def ghost_predicted(u_star: wp.array2d(dtype=wp.vec2d), src: wp.array(dtype=wp.int32),
                    scale: wp.array(dtype=wp.vec2d), shift: wp.array(dtype=wp.vec2d),
                    accel: wp.vec2d, dt: wp.array(dtype=wp.float64), num_real: int,
                    status: wp.array(dtype=wp.int32)):
    """Ghosts of the predicted velocity u* [m/s]: the wall rule holds for u* - dt f_w, f_w
    [m/s^2] the body force the walls' hydrostatic pressure takes back (eq. 8 gives
    u** = u* - dt f_w for P = rho f_w.x), so u*_g = scale (u* - dt f_w) + shift + dt f_w:
    u*.n = U.n + dt/rho dP/dn at a wall, and a resting box's u* = dt f_w has no divergence.
    f_w = 0: the ghosts of ``ghost_vectors``."""
    b, g = wp.tid()
    if status[b] != RUNNING:
        return
    v = u_star[b, src[g]]
    a = scale[g]
    h = dt[b]
    u_star[b, num_real + g] = (wp.vec2d(a[0] * v[0], a[1] * v[1]) + shift[g]
                               + wp.vec2d((ONE - a[0]) * h * accel[0], (ONE - a[1]) * h * accel[1]))


@wp.kernel(module=FLUID_MODULE)
def ghost_scalars(s: wp.array2d(dtype=wp.float64), src: wp.array(dtype=wp.int32),
                  jump: wp.array(dtype=wp.float64), num_real: int,
                  status: wp.array(dtype=wp.int32)):
    """Ghost pressures [Pa]: s[b, N+g] = s[b, src[g]] + jump[g], jump the hydrostatic
    difference rho f_w.(x_g - x_src) across a wall (dP/dn = rho f_w.n; jellywarp.fluid), or
    none (an empty array: Neumann dP/dn = 0, or periodic)."""
    b, g = wp.tid()
    if status[b] != RUNNING:
        return
    value = s[b, src[g]]
    if jump.shape[0] > 0:
        value += jump[g]
    s[b, num_real + g] = value


# --------------------------------------------------------------------------------------------
# The step: viscous predictor, pressure system, projection
# --------------------------------------------------------------------------------------------
@wp.kernel(module=FLUID_MODULE)
def viscous_predictor(grid: Grid, presence: Presence, u: wp.array2d(dtype=wp.vec2d),
                      nu: wp.float64, force: wp.vec2d, dt: wp.array(dtype=wp.float64),
                      status: wp.array(dtype=wp.int32), u_star: wp.array2d(dtype=wp.vec2d)):
    """Explicit viscous term (sec. 6): u* = u + dt (nu <lap u> + f), nu [m^2/s], f [m/s^2],
    dt [s] the creature's own step."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    lap = laplacian_at(grid, presence.cut, b, i, u)
    u_star[b, i] = u[b, i] + (lap * nu + force) * dt[b]


@wp.kernel(module=FLUID_MODULE)
def pressure_rhs(grid: Grid, presence: Presence, u_star: wp.array2d(dtype=wp.vec2d),
                 rho: wp.float64, dt: wp.array(dtype=wp.float64),
                 jump: wp.array(dtype=wp.float64), accel: wp.vec2d,
                 status: wp.array(dtype=wp.int32), div: wp.array2d(dtype=wp.float64),
                 rhs: wp.array2d(dtype=wp.float64)):
    """Right side of eq. 9 [Pa/m^2]: rho/dt <div u*> at water nodes, 0 at nodes under a body
    (their identity rows keep P = 0); the divergence itself is kept too. rhs has N + 1 columns;
    the last (the level constraint's) stays 0.

    A wall ghost's pressure is its node's plus the known jump[g] (``ghost_scalars``), and
    eq. 9's matrix reads the node (a ghost's column is its source): the jump's share of the
    Laplacian, sum over node i's kept ghost neighbours of c_ij jump_j, moves to the right side
    (none with an empty ``jump``). Across a pair a body cuts, the pressure goes on as the
    hydrostatic field of gradient ``accel`` = rho f_w [Pa/m]: that pair's share of eq. 5, c_ij
    accel.(x_j - x_i), moves to the right side too (none where accel = 0)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    d = divergence_at(grid, presence.cut, b, i, u_star)
    div[b, i] = d
    if is_active(presence.active, b, i):
        value = rho / dt[b] * d
        if jump.shape[0] > 0:
            value -= ghost_jump_laplacian(grid, presence.cut, b, i, jump)
        if accel[0] != ZERO or accel[1] != ZERO:
            value -= cut_hydrostatic_laplacian(grid, presence.cut, b, i, accel)
        rhs[b, i] = value
    else:
        rhs[b, i] = ZERO


@wp.kernel(module=FLUID_MODULE)
def pressure_matrix(grid: Grid, presence: Presence, pattern: Pattern,
                    status: wp.array(dtype=wp.int32), values: wp.array2d(dtype=wp.float64)):
    """The values of eq. 9's bordered matrix [1/m^2] written straight into its fixed CSR pattern
    (jellywarp.poisson): row i of creature b.

    A water node's row is the Laplacian eq. 5: c_ij = 2d w_ij / (lambda_i n0_i) at the column
    of neighbour j (a ghost's column is its source node, which folds the wall and periodic
    conditions in, the walls' hydrostatic jumps going to the right side, ``pressure_rhs``;
    repeated columns sum), -sum_j c_ij on the diagonal, pairs a body cuts left at
    explicit zeros. A node under a body has an identity row and stays out of the level
    constraint. The border (last column and last row) holds ``level`` at water nodes: the
    constraint sum(P) = 0 with a Lagrange multiplier, which pins the pressure level of the
    closed box."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    x = grid.x
    nbr = grid.nbr
    cut = presence.cut
    active = presence.active
    row_start = pattern.row_start
    pair_slot = pattern.pair_slot
    diag_slot = pattern.diag_slot
    level = pattern.level
    n = row_start.shape[0] - 2   # N real nodes; row N is the border row
    for s in range(row_start[i], row_start[i + 1]):
        values[b, s] = ZERO
    border_column = row_start[i + 1] - 1   # column N is the last of every row
    border_row = row_start[n] + i          # row N holds columns 0..N-1 in order
    if not is_active(active, b, i):
        values[b, diag_slot[i]] = ONE
        values[b, border_row] = ZERO
        return
    scale = TWO * DIM / (grid.lam[i] * grid.n0[i])
    diag = ZERO
    for k in range(grid.count[i]):
        if pair_kept(cut, b, i, k):
            c = scale * weight(wp.length(x[nbr[i, k]] - x[i]), grid.re[i])
            values[b, pair_slot[i, k]] += c
            diag -= c
    values[b, diag_slot[i]] += diag
    values[b, border_column] = level
    values[b, border_row] = level


@wp.kernel(module=FLUID_MODULE)
def combine_pressure(p_a: wp.array2d(dtype=wp.float64), p_b: wp.array2d(dtype=wp.float64),
                     body_velocity: wp.array(dtype=wp.float64), status: wp.array(dtype=wp.int32),
                     p: wp.array2d(dtype=wp.float64)):
    """Node pressure [Pa] of creature b: P = P_a + V P_b, V its body's velocity [m/s] (P is
    linear in V, sec. 4); P = P_a in a fluid-only batch (empty p_b)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    value = p_a[b, i]
    if p_b.shape[0] > 0:
        value += body_velocity[b] * p_b[b, i]
    p[b, i] = value


@wp.kernel(module=FLUID_MODULE)
def projection(grid: Grid, presence: Presence,
               p: wp.array2d(dtype=wp.float64), u_star: wp.array2d(dtype=wp.vec2d),
               rho: wp.float64, dt: wp.array(dtype=wp.float64), accel: wp.vec2d,
               status: wp.array(dtype=wp.int32), u_new: wp.array2d(dtype=wp.vec2d)):
    """Eq. 8: u** = u* - dt/rho <grad P>, with P [Pa], rho [kg/m^3], dt [s]; across a pair a
    body cuts the pressure goes on as the hydrostatic field of gradient accel = rho f_w [Pa/m]
    (``pressure_rhs``), that pair's share of eq. 4 added (none where accel = 0)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    g = gradient_at(grid, presence.cut, b, i, p)
    if accel[0] != ZERO or accel[1] != ZERO:
        g += cut_hydrostatic_gradient(grid, presence.cut, b, i, accel)
    u_new[b, i] = u_star[b, i] - g * (dt[b] / rho)


# --------------------------------------------------------------------------------------------
# Lagrangian move with box walls and periodic boundaries (sec. 4 and 6, step 5)
# --------------------------------------------------------------------------------------------
@wp.kernel(module=FLUID_MODULE)
def advect_in_box(x: wp.array(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d),
                  u_star: wp.array2d(dtype=wp.vec2d), dt: wp.array(dtype=wp.float64),
                  walls: BoxWalls, reflecting: int, walled_force: wp.vec2d,
                  step: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                  x_new: wp.array2d(dtype=wp.vec2d), u_new: wp.array2d(dtype=wp.vec2d)):
    """Move real particles by dt u** [m]; a wall is an elastic reflector (sec. 4).

    They carry u**, or with ``reflecting`` (method.projection = "reflect") at odd steps
    2 u** - u* + dt f_w: the pressure's impulse, less its hydrostatic part (f_w the body force
    along walled axes [m/s^2]), applied twice turns the divergence the last move made back
    instead of removing it with its energy (advection-reflection, Zehnder, Narain & Thomaszewski
    2018; step 0 projects, so a start out of balance is not reflected). A particle crossing a
    wall is reflected back across it, its normal velocity reversed; the ghosts hold the no-slip.
    Across a periodic side it is not wrapped: the moved particles feed only the remap, and their
    periodic ghost images (built from these positions) cover the other side."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    lo = walls.lo
    hi = walls.hi
    p = x[i] + u[b, i] * dt[b]
    v = carried_velocity(u[b, i], u_star[b, i], walled_force, dt[b], reflecting, step[b])
    for a in range(2):
        periodic = walls.periodic_x
        if a == 1:
            periodic = walls.periodic_y
        if periodic == 0:
            if p[a] < lo[a]:
                p[a] = TWO * lo[a] - p[a]
                v[a] = -v[a]
            if p[a] > hi[a]:
                p[a] = TWO * hi[a] - p[a]
                v[a] = -v[a]
    x_new[b, i] = p
    u_new[b, i] = v


# --------------------------------------------------------------------------------------------
# Diagnostics, the step's record and checks, and the new state
# --------------------------------------------------------------------------------------------
@wp.kernel(module=FLUID_MODULE)
def step_diagnostics(u: wp.array2d(dtype=wp.vec2d), div_before: wp.array2d(dtype=wp.float64),
                     div_after: wp.array2d(dtype=wp.float64), active: wp.array2d(dtype=wp.int32),
                     cell_area: wp.float64, rho: wp.float64, status: wp.array(dtype=wp.int32),
                     acc: wp.array2d(dtype=wp.float64)):
    """Over creature b's water nodes: acc[b, ACC_KINETIC] += 1/2 rho |u|^2 dA [J/m]; the
    largest |u| [m/s], |div u*| and |div u**| [1/s]."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if not is_active(active, b, i):
        return
    v = u[b, i]
    wp.atomic_add(acc, b, ACC_KINETIC, HALF * rho * wp.dot(v, v) * cell_area)
    wp.atomic_max(acc, b, ACC_MAX_SPEED, wp.length(v))
    wp.atomic_max(acc, b, ACC_DIV_BEFORE, wp.abs(div_before[b, i]))
    wp.atomic_max(acc, b, ACC_DIV_AFTER, wp.abs(div_after[b, i]))


@wp.func
def flag(fault: wp.array(dtype=wp.int32), fault_value: wp.array(dtype=wp.float64), b: int,
         code: int, value: wp.float64):
    """Record creature b's first failed check (its code and the offending value); of threads
    that flag at once, one wins (compare-and-swap) and writes its value."""
    if wp.atomic_cas(fault, b, FAULT_NONE, code) == FAULT_NONE:
        fault_value[b] = value


@wp.kernel(module=FLUID_MODULE)
def commit_fluid(u_next: wp.array2d(dtype=wp.vec2d), p_next: wp.array2d(dtype=wp.float64),
                 rows: wp.array(dtype=wp.int32), nx: int, num_real: int,
                 status: wp.array(dtype=wp.int32),
                 u: wp.array2d(dtype=wp.vec2d), p: wp.array2d(dtype=wp.float64)):
    """The step's velocity and pressure become creature b's state, moved down by rows[b] rows of
    nx nodes when its grid follows its body (node i takes the value of node i + rows nx; rows
    entering ahead start at rest). rows is 0 unless the grid follows."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    j = i + rows[b] * nx
    if j >= 0 and j < num_real:
        u[b, i] = u_next[b, j]
        p[b, i] = p_next[b, j]
    else:
        u[b, i] = wp.vec2d(ZERO, ZERO)
        p[b, i] = ZERO


@wp.kernel(module=FLUID_MODULE)
def record_step(acc: wp.array2d(dtype=wp.float64), residual: wp.array(dtype=wp.float64),
                h: wp.float64, max_cfl: wp.float64, progress: Progress,
                history: wp.array3d(dtype=wp.float64)):
    """Creature b's record of its step (time [s], dt [s], worst solver residual, kinetic energy
    [J/m], max |u| [m/s], max |div u*| and |div u**| [1/s]) in history row step mod rows, and
    the checks: NaN or Inf, a CFL number max |u| dt / h past max_cfl."""
    b = wp.tid()
    status = progress.status
    if status[b] != RUNNING:
        return
    step = progress.step
    dt = progress.dt
    fault = progress.fault
    fault_value = progress.fault_value
    row = step[b] % history.shape[1]
    t = wp.float64(step[b] + 1) * dt[b]
    ke = acc[b, ACC_KINETIC]
    umax = acc[b, ACC_MAX_SPEED]
    history[b, row, H_TIME] = t
    history[b, row, H_DT] = dt[b]
    history[b, row, H_SOLVER_RESIDUAL] = residual[b]
    history[b, row, H_KINETIC_ENERGY] = ke
    history[b, row, H_MAX_SPEED] = umax
    history[b, row, H_MAX_DIVERGENCE_BEFORE] = acc[b, ACC_DIV_BEFORE]
    history[b, row, H_MAX_DIVERGENCE] = acc[b, ACC_DIV_AFTER]
    if not wp.isfinite(ke):
        flag(fault, fault_value, b, FAULT_KINETIC, ke)
    if not wp.isfinite(umax):
        flag(fault, fault_value, b, FAULT_SPEED, umax)
    if not wp.isfinite(acc[b, ACC_DIV_AFTER]):
        flag(fault, fault_value, b, FAULT_DIVERGENCE, acc[b, ACC_DIV_AFTER])
    if not wp.isfinite(residual[b]):
        flag(fault, fault_value, b, FAULT_RESIDUAL, residual[b])
    cfl = umax * dt[b] / h
    if cfl > max_cfl:
        flag(fault, fault_value, b, FAULT_CFL, cfl)


@wp.kernel(module=FLUID_MODULE)
def end_step(progress: Progress):
    """The last launch of a step: creature b's step count, and its status: FAILED at the first
    fault of this step's kernels (its record of this step is not one to keep), DONE after its
    last step."""
    b = wp.tid()
    status = progress.status
    if status[b] != RUNNING:
        return
    step = progress.step
    fault = progress.fault
    n_steps = progress.n_steps
    step[b] = step[b] + 1
    if fault[b] != FAULT_NONE:
        status[b] = FAILED
    elif step[b] >= n_steps[b]:
        status[b] = DONE
