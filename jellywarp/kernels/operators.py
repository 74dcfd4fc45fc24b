"""Warp functions and kernels of the fluid's operators (paper sec. 4 and 6; Yoon, Koshizuka &
Oka 1999): the weight eq. 2, the neighbour search and the per-grid tables (r_e, n^0, lambda),
and the gradient, Laplacian and divergence eqs. 4, 5, 7 as functions the step's kernels share.

Every operator of node ``i`` uses its own ``r_e[i]`` (gather form), which is why the pressure
matrix is unsymmetric once ``r_e`` varies (sec. 4). A body cuts pairs per creature:
``cut[b, i, k] = 1`` leaves pair k of node i out of every operator (kernels.structs.Presence;
empty without a body). Conventions: kernels/fluid.py.
"""

import warp as wp

from .layout import DIM, FLUID_MODULE, ONE, RUNNING, TWO, ZERO
from .structs import Grid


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


# --------------------------------------------------------------------------------------------
# Neighbour search (sec. 6, step 1), once per grid
# --------------------------------------------------------------------------------------------
@wp.kernel(module=FLUID_MODULE)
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


@wp.kernel(module=FLUID_MODULE)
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
@wp.kernel(module=FLUID_MODULE)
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


@wp.kernel(module=FLUID_MODULE)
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
def gradient_at(grid: Grid, cut: wp.array3d(dtype=wp.uint8), b: int, i: int,
                phi: wp.array2d(dtype=wp.float64)) -> wp.vec2d:
    """Eq. 4: d/n0 sum_j (phi_j - phi_i) (x_j - x_i) / |x_j - x_i|^2 w_ij  [phi/m]."""
    x = grid.x
    re = grid.re
    nbr = grid.nbr
    count = grid.count
    n0 = grid.n0
    g = wp.vec2d(ZERO, ZERO)
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            j = nbr[i, k]
            r = x[j] - x[i]
            d2 = wp.dot(r, r)
            g += r * ((phi[b, j] - phi[b, i]) / d2 * weight(wp.sqrt(d2), re[i]))
    return g * (DIM / n0[i])


@wp.func
def laplacian_at(grid: Grid, cut: wp.array3d(dtype=wp.uint8), b: int, i: int,
                 u: wp.array2d(dtype=wp.vec2d)) -> wp.vec2d:
    """Eq. 5 on each component: 2d/(lambda n0) sum_j (u_j - u_i) w_ij  [u/m^2]."""
    x = grid.x
    re = grid.re
    nbr = grid.nbr
    count = grid.count
    n0 = grid.n0
    lam = grid.lam
    s = wp.vec2d(ZERO, ZERO)
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            j = nbr[i, k]
            s += (u[b, j] - u[b, i]) * weight(wp.length(x[j] - x[i]), re[i])
    return s * (TWO * DIM / (lam[i] * n0[i]))


@wp.func
def divergence_at(grid: Grid, cut: wp.array3d(dtype=wp.uint8), b: int, i: int,
                  u: wp.array2d(dtype=wp.vec2d)) -> wp.float64:
    """Eq. 7: d/n0 sum_j (u_j - u_i).(x_j - x_i) / |x_j - x_i|^2 w_ij  [1/s]."""
    x = grid.x
    re = grid.re
    nbr = grid.nbr
    count = grid.count
    n0 = grid.n0
    s = ZERO
    for k in range(count[i]):
        if pair_kept(cut, b, i, k):
            j = nbr[i, k]
            r = x[j] - x[i]
            d2 = wp.dot(r, r)
            s += wp.dot(u[b, j] - u[b, i], r) / d2 * weight(wp.sqrt(d2), re[i])
    return s * (DIM / n0[i])


@wp.func
def ghost_jump_laplacian(grid: Grid, cut: wp.array3d(dtype=wp.uint8), b: int, i: int,
                         jump: wp.array(dtype=wp.float64)) -> wp.float64:
    """Eq. 5's share of the ghosts' pressure jumps at node i [Pa/m^2]: 2d/(lambda n0) sum over
    kept ghost neighbours j of w_ij jump_j."""
    x = grid.x
    nbr = grid.nbr
    n = grid.re.shape[0]   # ghost j is point N + g
    s = ZERO
    for k in range(grid.count[i]):
        j = nbr[i, k]
        if j >= n and pair_kept(cut, b, i, k):
            s += jump[j - n] * weight(wp.length(x[j] - x[i]), grid.re[i])
    return s * (TWO * DIM / (grid.lam[i] * grid.n0[i]))


@wp.func
def cut_hydrostatic_laplacian(grid: Grid, cut: wp.array3d(dtype=wp.uint8), b: int, i: int,
                              accel: wp.vec2d) -> wp.float64:
    """Eq. 5's share of the pairs a body cuts at node i for a hydrostatic field of gradient
    ``accel`` (rho f_w [Pa/m]): 2d/(lambda n0) sum over cut pairs j of w_ij accel.(x_j - x_i)
    [Pa/m^2]. 0 without a body."""
    s = ZERO
    if cut.shape[0] == 0:
        return s
    x = grid.x
    for k in range(grid.count[i]):
        if not pair_kept(cut, b, i, k):
            r = x[grid.nbr[i, k]] - x[i]
            s += wp.dot(accel, r) * weight(wp.length(r), grid.re[i])
    return s * (TWO * DIM / (grid.lam[i] * grid.n0[i]))


@wp.func
def cut_hydrostatic_gradient(grid: Grid, cut: wp.array3d(dtype=wp.uint8), b: int, i: int,
                             accel: wp.vec2d) -> wp.vec2d:
    """Eq. 4's share of the pairs a body cuts at node i for a hydrostatic field of gradient
    ``accel`` (rho f_w [Pa/m]): d/n0 sum over cut pairs j of accel.r r / r^2 w_ij [Pa/m]. 0
    without a body."""
    g = wp.vec2d(ZERO, ZERO)
    if cut.shape[0] == 0:
        return g
    x = grid.x
    for k in range(grid.count[i]):
        if not pair_kept(cut, b, i, k):
            r = x[grid.nbr[i, k]] - x[i]
            d2 = wp.dot(r, r)
            g += r * (wp.dot(accel, r) / d2 * weight(wp.sqrt(d2), grid.re[i]))
    return g * (DIM / grid.n0[i])


@wp.kernel(module=FLUID_MODULE)
def gradient(grid: Grid, cut: wp.array3d(dtype=wp.uint8), phi: wp.array2d(dtype=wp.float64),
             out: wp.array2d(dtype=wp.vec2d)):
    """Eq. 4 at every real node of every creature."""
    b, i = wp.tid()
    out[b, i] = gradient_at(grid, cut, b, i, phi)


@wp.kernel(module=FLUID_MODULE)
def laplacian(grid: Grid, cut: wp.array3d(dtype=wp.uint8), u: wp.array2d(dtype=wp.vec2d),
              out: wp.array2d(dtype=wp.vec2d)):
    """Eq. 5 at every real node of every creature, componentwise."""
    b, i = wp.tid()
    out[b, i] = laplacian_at(grid, cut, b, i, u)


@wp.kernel(module=FLUID_MODULE)
def divergence(grid: Grid, cut: wp.array3d(dtype=wp.uint8), u: wp.array2d(dtype=wp.vec2d),
               status: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.float64)):
    """Eq. 7 at every real node of every running creature [1/s] (after the projection: div u**)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    out[b, i] = divergence_at(grid, cut, b, i, u)

