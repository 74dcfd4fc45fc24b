"""Warp kernels of the particle-gridless hybrid fluid (paper sec. 4 and 6; Yoon, Koshizuka & Oka 1999).

Conventions
-----------
* 2D, SI units. Positions and fields are float64 (``wp.vec2d``, ``wp.float64``); the hash grids
  alone work on float32 ``vec3`` copies at z = 0, and every candidate they return is checked
  against the exact float64 distance.
* A batch of B creatures shares one node grid. The point set of the grid is ``N`` real nodes
  followed by ``G`` ghost points (mirror images across a no-slip wall, or periodic images).
  Ghost ``g`` (slot ``N + g``) copies real point ``src[g]``: position ``x_g = M x_src + c``
  (``M = diag(mirror)``), velocity ``u_g = a * u_src + b`` (componentwise), scalar
  ``s_g = s_src``. Node fields are 2D arrays ``[b, i]`` of B rows; step kernels are launched
  with ``dim = (B, N)`` (or ``(B, G)``) and return at once for a creature whose ``status`` is
  not ``RUNNING`` (finished or stopped: frozen).
* Neighbour lists are the uncut fixed-width rows ``nbr[i, k]``, ``k < count[i]``, of point
  indices (real or ghost) within the effective radius ``r_e[i]`` of real node ``i``, the node
  itself excluded, shared by the batch. A body cuts pairs per creature: ``cut[b, i, k] = 1``
  leaves pair k of node i out of every operator. A fluid-only batch passes a cut array of shape
  (0, 0, 0) (and empty ``active`` and ``contour`` arrays): nothing of a body is allocated.
* Every operator of node ``i`` uses its own ``r_e[i]`` (gather form), which is why the pressure
  matrix is unsymmetric once ``r_e`` varies (sec. 4).
"""

import warp as wp

from .geometry import crosses_contour

ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))
TWO = wp.constant(wp.float64(2.0))
HALF = wp.constant(wp.float64(0.5))
DIM = wp.constant(wp.float64(2.0))  # d, the number of space dimensions
FAR = wp.constant(wp.float64(1.0e300))

RUNNING = wp.constant(0)   # status of a creature: still stepping
DONE = wp.constant(1)      # ran all its steps
FAILED = wp.constant(2)    # stopped by a check (fault says which)

# columns of the per-creature accumulators acc[b, :], zeroed every step
ACC_KINETIC = wp.constant(0)      # kinetic energy of the water [J/m]
ACC_MAX_SPEED = wp.constant(1)    # max |u| [m/s]
ACC_DIV_BEFORE = wp.constant(2)   # max |div u*| [1/s]
ACC_DIV_AFTER = wp.constant(3)    # max |div u**| [1/s]
ACC_FORCE_A = wp.constant(4)      # y wall force of P_a [N/m]
ACC_FORCE_B = wp.constant(5)      # y wall force of P_b per unit body velocity [N s/m^2]
ACC_PAPER_PRESSURE = wp.constant(6)   # eqs. 10-12 pressure force, y [N/m]
ACC_PAPER_VISCOUS = wp.constant(7)    # eqs. 10-12 viscous force, y [N/m]
ACC_INSIDE = wp.constant(8)       # moved particles that ended the step inside a body
ACC_REFLECTED = wp.constant(9)    # moved particles reflected off a body
NUM_ACC = 10

# fault codes: the first check a creature fails (the host turns them into messages)
FAULT_NONE = wp.constant(0)
FAULT_KINETIC = wp.constant(1)        # kinetic energy not finite
FAULT_SPEED = wp.constant(2)          # max speed not finite
FAULT_DIVERGENCE = wp.constant(3)     # divergence not finite
FAULT_RESIDUAL = wp.constant(4)       # solver residual not finite
FAULT_CFL = wp.constant(5)            # CFL number past time.max_cfl (value: the CFL number)
FAULT_ADDED_MASS = wp.constant(6)     # added mass not positive (value: the added mass)
FAULT_STENCIL = wp.constant(7)        # a wall element sees no water node
FAULT_INSIDE = wp.constant(8)         # a particle ended the step inside the body (value: count)
FAULT_VELOCITY = wp.constant(9)       # the body's velocity is not finite

# columns of the per-step history rows; a fluid batch keeps the first NUM_FLUID_FIELDS
H_TIME = wp.constant(0)
H_DT = wp.constant(1)
H_RESIDUAL = wp.constant(2)
H_KINETIC = wp.constant(3)
H_MAX_SPEED = wp.constant(4)
H_DIV_BEFORE = wp.constant(5)
H_DIV_AFTER = wp.constant(6)
NUM_FLUID_FIELDS = 7

mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)
vec6d = wp.types.vector(length=6, dtype=wp.float64)


# --------------------------------------------------------------------------------------------
# Weight function, point conversions, ghosts
# --------------------------------------------------------------------------------------------
@wp.func
def weight(r: wp.float64, re: wp.float64) -> wp.float64:
    """Eq. 2, dimensionless: 2 - (2r/r_e)^2 for r < r_e/2, (2r/r_e - 2)^2 for r < r_e, else 0."""
    s = TWO * r / re
    if s < ONE:
        return TWO - s * s
    if s < TWO:
        return (s - TWO) * (s - TWO)
    return ZERO


@wp.func
def pair_kept(cut: wp.array3d(dtype=wp.uint8), b: int, i: int, k: int) -> bool:
    """Whether pair k of node i belongs to creature b's water (no body cuts it)."""
    if cut.shape[0] == 0:
        return True
    return cut[b, i, k] == wp.uint8(0)


@wp.func
def is_active(active: wp.array2d(dtype=wp.int32), b: int, i: int) -> bool:
    """Whether real node i is water for creature b (always, in a fluid-only batch)."""
    if active.shape[0] == 0:
        return True
    return active[b, i] == 1


@wp.kernel
def to_grid_points(x: wp.array(dtype=wp.vec2d), out: wp.array(dtype=wp.vec3)):
    """float64 positions [m] -> float32 vec3 at z = 0 for ``wp.HashGrid``."""
    i = wp.tid()
    out[i] = wp.vec3(wp.float32(x[i][0]), wp.float32(x[i][1]), 0.0)


@wp.kernel
def moved_grid_points(x: wp.array2d(dtype=wp.vec2d), out: wp.array2d(dtype=wp.vec3)):
    """The moved particles of every creature [m] -> float32 vec3 at z = 0 for the grouped hash
    grid (the creature index is the point's group, so the creatures overlap in space)."""
    b, j = wp.tid()
    p = x[b, j]
    out[b, j] = wp.vec3(wp.float32(p[0]), wp.float32(p[1]), 0.0)


@wp.kernel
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


@wp.kernel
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


@wp.kernel
def ghost_scalars(s: wp.array2d(dtype=wp.float64), src: wp.array(dtype=wp.int32),
                  num_real: int, status: wp.array(dtype=wp.int32)):
    """Ghost scalars (pressure, Neumann or periodic): s[b, N+g] = s[b, src[g]]."""
    b, g = wp.tid()
    if status[b] != RUNNING:
        return
    s[b, num_real + g] = s[b, src[g]]


# --------------------------------------------------------------------------------------------
# Neighbour search (sec. 6, step 1), once per grid
# --------------------------------------------------------------------------------------------
@wp.kernel
def effective_radius(grid: wp.uint64, grid_points: wp.array(dtype=wp.vec3),
                     x: wp.array(dtype=wp.vec2d), re_base: wp.float64, re_max: wp.float64,
                     target: wp.float64, re: wp.array(dtype=wp.float64)):
    """Per-node effective radius r_e [m], so that every node sees about ``target`` neighbours.

    Counts points within ``re_base`` and widens the ball as r_e = re_base * sqrt(target / count)
    (in 2D the count grows as r_e^2), clamped to [re_base, re_max].
    """
    i = wp.tid()
    xi = x[i]
    count = int(0)
    q = wp.hash_grid_query(grid, grid_points[i], wp.float32(re_base) * 1.001)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j != i:
            if wp.length(x[j] - xi) < re_base:
                count += 1
    r = re_base
    if wp.float64(count) < target:
        r = re_base * wp.sqrt(target / wp.max(wp.float64(count), ONE))
    re[i] = wp.min(r, re_max)


@wp.kernel
def find_neighbours(grid: wp.uint64, grid_points: wp.array(dtype=wp.vec3),
                    x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                    nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                    overflow: wp.array(dtype=wp.int32)):
    """Neighbour lists: every point j != i with |x_j - x_i| < r_e[i]; ``overflow`` counts losses."""
    i = wp.tid()
    xi = x[i]
    rei = re[i]
    width = nbr.shape[1]
    n = int(0)
    q = wp.hash_grid_query(grid, grid_points[i], wp.float32(rei) * 1.001)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if j != i:
            if wp.length(x[j] - xi) < rei:
                if n < width:
                    nbr[i, n] = wp.int32(j)
                    n += 1
                else:
                    wp.atomic_add(overflow, 0, 1)
    count[i] = wp.int32(n)


# --------------------------------------------------------------------------------------------
# Particle number density and the Laplacian's lambda, once per grid
# --------------------------------------------------------------------------------------------
@wp.kernel
def number_density(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                   nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                   n: wp.array(dtype=wp.float64)):
    """Eq. 3, dimensionless: <n>_i = sum_j w(|x_j - x_i|). Used as n^0 of node i in eqs. 4, 5, 7
    (the uncut lattice's, also where a body cuts pairs: MPS's reference number density).
    A node with no neighbours gets 1, so its empty sums stay finite."""
    i = wp.tid()
    s = ZERO
    for k in range(count[i]):
        s += weight(wp.length(x[nbr[i, k]] - x[i]), re[i])
    if s == ZERO:
        s = ONE
    n[i] = s


@wp.kernel
def laplacian_lambda(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                     nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                     continuum: int, lam: wp.array(dtype=wp.float64)):
    """lambda of eq. 5 [m^2].

    ``continuum = 0`` (default): the lattice-consistent value sum_j w r^2 / sum_j w, which makes
    eq. 5 exact for quadratic fields on a symmetric stencil. ``continuum = 1``: the paper's
    31/140 r_e^2, the continuum integral of eq. 2 (1.33x smaller than the lattice value at
    r_e = 2.1 spacings, so it over-weights the Laplacian).
    """
    i = wp.tid()
    if continuum == 1:
        lam[i] = wp.float64(31.0 / 140.0) * re[i] * re[i]
        return
    sw = ZERO
    swr2 = ZERO
    for k in range(count[i]):
        d = wp.length(x[nbr[i, k]] - x[i])
        w = weight(d, re[i])
        sw += w
        swr2 += w * d * d
    if sw == ZERO:
        lam[i] = re[i] * re[i]  # no neighbours: any finite value
        return
    lam[i] = swr2 / sw


# --------------------------------------------------------------------------------------------
# Differential operators (eqs. 4, 5, 7) as functions, so the fused steps below share them
# --------------------------------------------------------------------------------------------
@wp.func
def gradient_at(b: int, i: int, x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                phi: wp.array2d(dtype=wp.float64)) -> wp.vec2d:
    """Eq. 4: d/n0 sum_j (phi_j - phi_i) (x_j - x_i) / |x_j - x_i|^2 w_ij  [phi/m]."""
    g = wp.vec2d(ZERO, ZERO)
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            j = nbr[i, k]
            r = x[j] - x[i]
            d2 = wp.dot(r, r)
            g += r * ((phi[b, j] - phi[b, i]) / d2 * weight(wp.sqrt(d2), re[i]))
    return g * (DIM / n0[i])


@wp.func
def laplacian_at(b: int, i: int, x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                 nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                 cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                 lam: wp.array(dtype=wp.float64), u: wp.array2d(dtype=wp.vec2d)) -> wp.vec2d:
    """Eq. 5 on each component: 2d/(lambda n0) sum_j (u_j - u_i) w_ij  [u/m^2]."""
    s = wp.vec2d(ZERO, ZERO)
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            j = nbr[i, k]
            s += (u[b, j] - u[b, i]) * weight(wp.length(x[j] - x[i]), re[i])
    return s * (TWO * DIM / (lam[i] * n0[i]))


@wp.func
def divergence_at(b: int, i: int, x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                  nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                  cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                  u: wp.array2d(dtype=wp.vec2d)) -> wp.float64:
    """Eq. 7: d/n0 sum_j (u_j - u_i).(x_j - x_i) / |x_j - x_i|^2 w_ij  [1/s]."""
    s = ZERO
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            j = nbr[i, k]
            r = x[j] - x[i]
            d2 = wp.dot(r, r)
            s += wp.dot(u[b, j] - u[b, i], r) / d2 * weight(wp.sqrt(d2), re[i])
    return s * (DIM / n0[i])


@wp.kernel
def gradient(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
             nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
             cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
             phi: wp.array2d(dtype=wp.float64), out: wp.array2d(dtype=wp.vec2d)):
    """Eq. 4 at every real node of every creature."""
    b, i = wp.tid()
    out[b, i] = gradient_at(b, i, x, re, nbr, count, cut, n0, phi)


@wp.kernel
def laplacian(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
              nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
              cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
              lam: wp.array(dtype=wp.float64), u: wp.array2d(dtype=wp.vec2d),
              out: wp.array2d(dtype=wp.vec2d)):
    """Eq. 5 at every real node of every creature, componentwise."""
    b, i = wp.tid()
    out[b, i] = laplacian_at(b, i, x, re, nbr, count, cut, n0, lam, u)


@wp.kernel
def divergence(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
               nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
               cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
               u: wp.array2d(dtype=wp.vec2d), status: wp.array(dtype=wp.int32),
               out: wp.array2d(dtype=wp.float64)):
    """Eq. 7 at every real node of every running creature [1/s] (after the projection: div u**)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    out[b, i] = divergence_at(b, i, x, re, nbr, count, cut, n0, u)


# --------------------------------------------------------------------------------------------
# The step: viscous predictor, pressure system, projection
# --------------------------------------------------------------------------------------------
@wp.kernel
def viscous_predictor(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                      nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                      cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                      lam: wp.array(dtype=wp.float64), u: wp.array2d(dtype=wp.vec2d),
                      nu: wp.float64, force: wp.vec2d, dt: wp.array(dtype=wp.float64),
                      status: wp.array(dtype=wp.int32), u_star: wp.array2d(dtype=wp.vec2d)):
    """Explicit viscous term (sec. 6): u* = u + dt (nu <lap u> + f), nu [m^2/s], f [m/s^2],
    dt [s] the creature's own step."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    lap = laplacian_at(b, i, x, re, nbr, count, cut, n0, lam, u)
    u_star[b, i] = u[b, i] + (lap * nu + force) * dt[b]


@wp.kernel
def pressure_rhs(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                 nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                 cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                 u_star: wp.array2d(dtype=wp.vec2d), rho: wp.float64,
                 dt: wp.array(dtype=wp.float64), active: wp.array2d(dtype=wp.int32),
                 status: wp.array(dtype=wp.int32), div: wp.array2d(dtype=wp.float64),
                 rhs: wp.array2d(dtype=wp.float64)):
    """Right side of eq. 9 [Pa/m^2]: rho/dt <div u*> at water nodes, 0 at nodes under a body
    (their identity rows keep P = 0); the divergence itself is kept too. rhs has N + 1 columns;
    the last (the level constraint's) stays 0."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    d = divergence_at(b, i, x, re, nbr, count, cut, n0, u_star)
    div[b, i] = d
    if is_active(active, b, i):
        rhs[b, i] = rho / dt[b] * d
    else:
        rhs[b, i] = ZERO


@wp.kernel
def pressure_matrix(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                    nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                    cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                    lam: wp.array(dtype=wp.float64), row_start: wp.array(dtype=wp.int32),
                    pair_slot: wp.array2d(dtype=wp.int32), diag_slot: wp.array(dtype=wp.int32),
                    level: wp.float64, active: wp.array2d(dtype=wp.int32),
                    status: wp.array(dtype=wp.int32), values: wp.array2d(dtype=wp.float64)):
    """The values of eq. 9's bordered matrix [1/m^2] written straight into its fixed CSR pattern
    (jellywarp.poisson): row i of creature b.

    A water node's row is the Laplacian eq. 5: c_ij = 2d w_ij / (lambda_i n0_i) at the column
    of neighbour j (a ghost's column is its source node, which folds the Neumann and periodic
    conditions in; repeated columns sum), -sum_j c_ij on the diagonal, pairs a body cuts left at
    explicit zeros. A node under a body has an identity row and stays out of the level
    constraint. The border (last column and last row) holds ``level`` at water nodes: the
    constraint sum(P) = 0 with a Lagrange multiplier, which pins the pressure level of the
    closed box."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    n = row_start.shape[0] - 2   # N real nodes; row N is the border row
    for s in range(row_start[i], row_start[i + 1]):
        values[b, s] = ZERO
    border_column = row_start[i + 1] - 1   # column N is the last of every row
    border_row = row_start[n] + i          # row N holds columns 0..N-1 in order
    if not is_active(active, b, i):
        values[b, diag_slot[i]] = ONE
        values[b, border_row] = ZERO
        return
    scale = TWO * DIM / (lam[i] * n0[i])
    diag = ZERO
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            c = scale * weight(wp.length(x[nbr[i, k]] - x[i]), re[i])
            values[b, pair_slot[i, k]] += c
            diag -= c
    values[b, diag_slot[i]] += diag
    values[b, border_column] = level
    values[b, border_row] = level


@wp.kernel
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


@wp.kernel
def projection(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
               nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
               cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
               p: wp.array2d(dtype=wp.float64), u_star: wp.array2d(dtype=wp.vec2d),
               rho: wp.float64, dt: wp.array(dtype=wp.float64), status: wp.array(dtype=wp.int32),
               u_new: wp.array2d(dtype=wp.vec2d)):
    """Eq. 8: u** = u* - dt/rho <grad P>, with P [Pa], rho [kg/m^3], dt [s]."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    u_new[b, i] = u_star[b, i] - gradient_at(b, i, x, re, nbr, count, cut, n0, p) * (dt[b] / rho)


# --------------------------------------------------------------------------------------------
# Lagrangian move with box walls and periodic boundaries (sec. 4 and 6, step 5)
# --------------------------------------------------------------------------------------------
@wp.kernel
def advect_in_box(x: wp.array(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d),
                  dt: wp.array(dtype=wp.float64), lo: wp.vec2d, hi: wp.vec2d, periodic_x: int,
                  periodic_y: int, status: wp.array(dtype=wp.int32),
                  x_new: wp.array2d(dtype=wp.vec2d), u_new: wp.array2d(dtype=wp.vec2d)):
    """Move real particles by dt u [m]; a wall is an elastic reflector (sec. 4).

    A particle that crosses a wall is reflected back across it and its normal velocity is
    reversed (elastic collision); the no-slip condition is held by the ghost velocities. Across
    a periodic side a particle is not wrapped: the moved particles feed only the remap, and their
    periodic ghost images (built from these positions) already cover the other side.
    """
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    v = u[b, i]
    p = x[i] + v * dt[b]
    for a in range(2):
        periodic = periodic_x
        if a == 1:
            periodic = periodic_y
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
# Eulerian phase: moved particles -> fixed nodes (sec. 4 and 6, step 6)
# --------------------------------------------------------------------------------------------
@wp.func
def remap_weight(xi: wp.vec2d, xj: wp.vec2d, radius: wp.float64,
                 contour: wp.array(dtype=wp.vec2d), near: bool) -> wp.float64:
    """Eq. 2 weight of sample xj for node xi, zero when the contour hides it (near a body)."""
    w = weight(wp.length(xj - xi), radius)
    if w > ZERO and near:
        if crosses_contour(xi, xj, contour):
            w = ZERO
    return w


@wp.func
def near_body(distance: wp.array2d(dtype=wp.float64), b: int, i: int,
              within: wp.float64) -> bool:
    """Whether node i lies within ``within`` [m] of creature b's body (never without one)."""
    if distance.shape[0] == 0:
        return False
    return distance[b, i] < within


@wp.kernel
def remap_shepard(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
                  u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
                  radius: wp.float64, contour: wp.array2d(dtype=wp.vec2d),
                  distance: wp.array2d(dtype=wp.float64), near_within: wp.float64,
                  status: wp.array(dtype=wp.int32), u_nodes: wp.array2d(dtype=wp.vec2d)):
    """Shepard interpolation (partition of unity), the paper's remap: u_i = sum w u_j / sum w.

    Weights are eq. 2 with the remap radius [m]. It adds a numerical viscosity of about
    0.24 h^2/dt when applied every step. ``moved``/``u_moved`` are the flat samples of every
    creature, hashed with the creature as group, so a node queries only its own creature's. For
    a node within ``near_within`` of its body a sample whose segment to the node crosses the
    (closed) contour is left out; a fluid-only batch passes empty contour and distance arrays.
    """
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    xi = nodes[i]
    near = near_body(distance, b, i, near_within)
    sw = ZERO
    su = wp.vec2d(ZERO, ZERO)
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001, b)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        w = remap_weight(xi, moved[j], radius, contour[b], near)
        sw += w
        su += u_moved[j] * w
    u_nodes[b, i] = su / sw


@wp.func
def quadratic_basis(d: wp.vec2d) -> vec6d:
    """Monomials 1, x, y, x^2, xy, y^2 of a scaled offset."""
    return vec6d(ONE, d[0], d[1], d[0] * d[0], d[0] * d[1], d[1] * d[1])


@wp.func
def cholesky6(m: mat66d) -> mat66d:
    """Lower Cholesky factor of a symmetric 6x6 m; a non-positive pivot is left as zero."""
    for c in range(6):
        s = m[c, c]
        for k in range(c):
            s -= m[c, k] * m[c, k]
        d = ZERO
        if s > ZERO:
            d = wp.sqrt(s)
        m[c, c] = d
        for r in range(c + 1, 6):
            t = m[r, c]
            for k in range(c):
                t -= m[r, k] * m[c, k]
            if d > ZERO:
                m[r, c] = t / d
            else:
                m[r, c] = ZERO
    return m


@wp.func
def cholesky_solve6(l: mat66d, b: vec6d) -> vec6d:
    """Solve L L^T a = b with L from cholesky6 (all pivots positive)."""
    y = vec6d()
    for r in range(6):
        t = b[r]
        for k in range(r):
            t -= l[r, k] * y[k]
        y[r] = t / l[r, r]
    a = vec6d()
    for rr in range(6):
        r = 5 - rr
        t = y[r]
        for k in range(r + 1, 6):
            t -= l[k, r] * a[k]
        a[r] = t / l[r, r]
    return a


@wp.func
def add_normal_equations(m: mat66d, p: vec6d, w: wp.float64) -> mat66d:
    """m + w p p^T for a symmetric m, its upper triangle and diagonal only (21 entries)."""
    for r in range(6):
        wr = w * p[r]
        for c in range(r, 6):
            m[r, c] = m[r, c] + wr * p[c]
    return m


@wp.kernel
def remap_mls2(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
               u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
               radius: wp.float64, contour: wp.array2d(dtype=wp.vec2d),
               distance: wp.array2d(dtype=wp.float64), near_within: wp.float64,
               status: wp.array(dtype=wp.int32), u_nodes: wp.array2d(dtype=wp.vec2d)):
    """Quadratic moving least squares remap, the default: fit a + b.d + d^T C d to the moved
    particles' velocity (weights eq. 2 with the remap radius [m]) and take its value at the node.

    Exact for quadratic fields, so it adds no numerical viscosity at leading order. The fit is
    done relative to the velocity of the first sample seen, which keeps its round-off small (a
    uniform stream stays uniform to the last bit). Samples are those of the node's own
    creature (the hash grid's group); samples hidden by the contour are left out as in
    remap_shepard. A node whose samples cannot determine a quadratic keeps their weighted mean
    (Shepard's value). Beside a body the fitted value is limited, component by component, to
    the range of its samples: a one-sided fit by the wall can overshoot (by the margin's tip, a
    node reached three times its neighbours' speed after 23 cycles of aurelia and stopped the
    run). One pass over the samples.
    """
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    xi = nodes[i]
    near = near_body(distance, b, i, near_within)
    body = contour[b]
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001, b)
    sw = ZERO
    su = wp.vec2d(ZERO, ZERO)
    ref = wp.vec2d(ZERO, ZERO)
    seen = bool(False)
    m = mat66d()
    bx = vec6d()
    by = vec6d()
    inv_r = ONE / radius
    lo = wp.vec2d(FAR, FAR)
    hi = wp.vec2d(-FAR, -FAR)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        w = remap_weight(xi, moved[j], radius, body, near)
        if w > ZERO:
            uj = u_moved[j]
            if not seen:
                ref = uj
                seen = True
            sw += w
            su += uj * w
            lo = wp.vec2d(wp.min(lo[0], uj[0]), wp.min(lo[1], uj[1]))
            hi = wp.vec2d(wp.max(hi[0], uj[0]), wp.max(hi[1], uj[1]))
            p = quadratic_basis((moved[j] - xi) * inv_r)
            m = add_normal_equations(m, p, w)
            du = uj - ref
            bx += p * (w * du[0])
            by += p * (w * du[1])
    mean = su / sw
    for r in range(6):
        for c in range(r):
            m[r, c] = m[c, r]
    # A node whose samples cannot fix a quadratic (too few, or all on a line, as beside a body)
    # keeps the weighted mean, Shepard's value: the smallest pivot of the fit, relative to its
    # diagonal entry, must exceed 1e-10.
    l = cholesky6(m)
    for c in range(6):
        if l[c, c] * l[c, c] <= wp.float64(1.0e-10) * m[c, c]:
            u_nodes[b, i] = mean
            return
    ax = cholesky_solve6(l, bx)
    ay = cholesky_solve6(l, by)
    fit = ref + wp.vec2d(ax[0], ay[0])
    if near:
        fit = wp.vec2d(wp.clamp(fit[0], lo[0], hi[0]), wp.clamp(fit[1], lo[1], hi[1]))
    u_nodes[b, i] = fit


# --------------------------------------------------------------------------------------------
# Diagnostics, the step's record and checks, and the new state
# --------------------------------------------------------------------------------------------
@wp.kernel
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


@wp.kernel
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


@wp.kernel
def record_step(acc: wp.array2d(dtype=wp.float64), residual: wp.array(dtype=wp.float64),
                dt: wp.array(dtype=wp.float64), h: wp.float64, max_cfl: wp.float64,
                step: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                fault: wp.array(dtype=wp.int32), fault_value: wp.array(dtype=wp.float64),
                history: wp.array3d(dtype=wp.float64)):
    """Creature b's record of its step (time [s], dt [s], worst solver residual, kinetic energy
    [J/m], max |u| [m/s], max |div u*| and |div u**| [1/s]) in history row step mod rows, and
    the checks: NaN or Inf, a CFL number max |u| dt / h past max_cfl."""
    b = wp.tid()
    if status[b] != RUNNING:
        return
    row = step[b] % history.shape[1]
    t = wp.float64(step[b] + 1) * dt[b]
    ke = acc[b, ACC_KINETIC]
    umax = acc[b, ACC_MAX_SPEED]
    history[b, row, H_TIME] = t
    history[b, row, H_DT] = dt[b]
    history[b, row, H_RESIDUAL] = residual[b]
    history[b, row, H_KINETIC] = ke
    history[b, row, H_MAX_SPEED] = umax
    history[b, row, H_DIV_BEFORE] = acc[b, ACC_DIV_BEFORE]
    history[b, row, H_DIV_AFTER] = acc[b, ACC_DIV_AFTER]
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


@wp.kernel
def end_step(n_steps: wp.array(dtype=wp.int32), fault: wp.array(dtype=wp.int32),
             step: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32)):
    """The last launch of a step: creature b's step count, and its status: FAILED at the first
    fault of this step's kernels (its record of this step is not one to keep), DONE after its
    last step."""
    b = wp.tid()
    if status[b] != RUNNING:
        return
    step[b] = step[b] + 1
    if fault[b] != FAULT_NONE:
        status[b] = FAILED
    elif step[b] >= n_steps[b]:
        status[b] = DONE
