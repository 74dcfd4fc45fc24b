"""Warp kernels of the particle-gridless hybrid fluid (paper sec. 4 and 6; Yoon, Koshizuka & Oka 1999).

Conventions
-----------
* 2D, SI units. Positions and fields are float64 (``wp.vec2d``, ``wp.float64``); the hash grid
  alone works on float32 ``vec3`` copies at z = 0, and every candidate it returns is checked
  against the exact float64 distance.
* The point set is ``N`` real nodes followed by ``G`` ghost points (mirror images across a
  no-slip wall, or periodic images). Ghost ``g`` (array slot ``N + g``) copies real point
  ``src[g]``: position ``x_g = M x_src + c`` (``M = diag(mirror)``), velocity
  ``u_g = a * u_src + b`` (componentwise), scalar ``s_g = s_src``.
* Neighbour lists are fixed-width rows ``nbr[i, k]``, ``k < count[i]``, of point indices (real or
  ghost) within the effective radius ``r_e[i]`` of real node ``i``, the node itself excluded.
  Every operator of node ``i`` uses its own ``r_e[i]`` (gather form), which is why the pressure
  matrix is unsymmetric once ``r_e`` varies (sec. 4).
"""

import warp as wp

from .geometry import crosses_contour

ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))
TWO = wp.constant(wp.float64(2.0))
HALF = wp.constant(wp.float64(0.5))
DIM = wp.constant(wp.float64(2.0))  # d, the number of space dimensions

mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)
vec6d = wp.types.vector(length=6, dtype=wp.float64)


# --------------------------------------------------------------------------------------------
# Weight function and geometry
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


@wp.kernel
def to_grid_points(x: wp.array(dtype=wp.vec2d), out: wp.array(dtype=wp.vec3)):
    """float64 positions [m] -> float32 vec3 at z = 0 for ``wp.HashGrid``."""
    i = wp.tid()
    out[i] = wp.vec3(wp.float32(x[i][0]), wp.float32(x[i][1]), 0.0)


@wp.kernel
def ghost_positions(x: wp.array(dtype=wp.vec2d), src: wp.array(dtype=wp.int32),
                    mirror: wp.array(dtype=wp.vec2d), offset: wp.array(dtype=wp.vec2d),
                    num_real: int):
    """Ghost positions [m]: x[N+g] = mirror[g] * x[src[g]] + offset[g] (componentwise)."""
    g = wp.tid()
    p = x[src[g]]
    m = mirror[g]
    x[num_real + g] = wp.vec2d(m[0] * p[0], m[1] * p[1]) + offset[g]


@wp.kernel
def ghost_vectors(u: wp.array(dtype=wp.vec2d), src: wp.array(dtype=wp.int32),
                  scale: wp.array(dtype=wp.vec2d), shift: wp.array(dtype=wp.vec2d),
                  num_real: int):
    """Ghost velocities [m/s]: u[N+g] = scale[g] * u[src[g]] + shift[g] (no-slip: -u + 2 U_wall)."""
    g = wp.tid()
    v = u[src[g]]
    a = scale[g]
    u[num_real + g] = wp.vec2d(a[0] * v[0], a[1] * v[1]) + shift[g]


@wp.kernel
def ghost_scalars(s: wp.array(dtype=wp.float64), src: wp.array(dtype=wp.int32), num_real: int):
    """Ghost scalars (pressure, Neumann or periodic): s[N+g] = s[src[g]]."""
    g = wp.tid()
    s[num_real + g] = s[src[g]]


# --------------------------------------------------------------------------------------------
# Neighbour search (sec. 6, step 1)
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
# Particle number density and the Laplacian's lambda
# --------------------------------------------------------------------------------------------
@wp.kernel
def number_density(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                   nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                   n: wp.array(dtype=wp.float64)):
    """Eq. 3, dimensionless: <n>_i = sum_j w(|x_j - x_i|). Used as n^0 of node i in eqs. 4, 5, 7.
    A node with no neighbours (inactive, under the bell) gets 1, so its empty sums stay finite."""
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
        lam[i] = re[i] * re[i]  # no neighbours (inactive node): any finite value
        return
    lam[i] = swr2 / sw


# --------------------------------------------------------------------------------------------
# Differential operators (eqs. 4, 5, 7) as functions, so the fused steps below share them
# --------------------------------------------------------------------------------------------
@wp.func
def gradient_at(i: int, x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                n0: wp.array(dtype=wp.float64), phi: wp.array(dtype=wp.float64)) -> wp.vec2d:
    """Eq. 4: d/n0 sum_j (phi_j - phi_i) (x_j - x_i) / |x_j - x_i|^2 w_ij  [phi/m]."""
    g = wp.vec2d(ZERO, ZERO)
    for k in range(count[i]):
        j = nbr[i, k]
        r = x[j] - x[i]
        d2 = wp.dot(r, r)
        g += r * ((phi[j] - phi[i]) / d2 * weight(wp.sqrt(d2), re[i]))
    return g * (DIM / n0[i])


@wp.func
def laplacian_at(i: int, x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                 nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                 n0: wp.array(dtype=wp.float64), lam: wp.array(dtype=wp.float64),
                 u: wp.array(dtype=wp.vec2d)) -> wp.vec2d:
    """Eq. 5 on each component: 2d/(lambda n0) sum_j (u_j - u_i) w_ij  [u/m^2]."""
    s = wp.vec2d(ZERO, ZERO)
    for k in range(count[i]):
        j = nbr[i, k]
        s += (u[j] - u[i]) * weight(wp.length(x[j] - x[i]), re[i])
    return s * (TWO * DIM / (lam[i] * n0[i]))


@wp.func
def divergence_at(i: int, x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                  nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                  n0: wp.array(dtype=wp.float64), u: wp.array(dtype=wp.vec2d)) -> wp.float64:
    """Eq. 7: d/n0 sum_j (u_j - u_i).(x_j - x_i) / |x_j - x_i|^2 w_ij  [1/s]."""
    s = ZERO
    for k in range(count[i]):
        j = nbr[i, k]
        r = x[j] - x[i]
        d2 = wp.dot(r, r)
        s += wp.dot(u[j] - u[i], r) / d2 * weight(wp.sqrt(d2), re[i])
    return s * (DIM / n0[i])


@wp.kernel
def gradient(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
             nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
             n0: wp.array(dtype=wp.float64), phi: wp.array(dtype=wp.float64),
             out: wp.array(dtype=wp.vec2d)):
    """Eq. 4 at every real node."""
    i = wp.tid()
    out[i] = gradient_at(i, x, re, nbr, count, n0, phi)


@wp.kernel
def laplacian(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
              nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
              n0: wp.array(dtype=wp.float64), lam: wp.array(dtype=wp.float64),
              u: wp.array(dtype=wp.vec2d), out: wp.array(dtype=wp.vec2d)):
    """Eq. 5 at every real node, componentwise."""
    i = wp.tid()
    out[i] = laplacian_at(i, x, re, nbr, count, n0, lam, u)


@wp.kernel
def divergence(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
               nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
               n0: wp.array(dtype=wp.float64), u: wp.array(dtype=wp.vec2d),
               out: wp.array(dtype=wp.float64)):
    """Eq. 7 at every real node [1/s]."""
    i = wp.tid()
    out[i] = divergence_at(i, x, re, nbr, count, n0, u)


# --------------------------------------------------------------------------------------------
# The step: viscous predictor, pressure system, projection
# --------------------------------------------------------------------------------------------
@wp.kernel
def viscous_predictor(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                      nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                      n0: wp.array(dtype=wp.float64), lam: wp.array(dtype=wp.float64),
                      u: wp.array(dtype=wp.vec2d), nu: wp.float64, force: wp.vec2d,
                      dt: wp.float64, u_star: wp.array(dtype=wp.vec2d)):
    """Explicit viscous term (sec. 6): u* = u + dt (nu <lap u> + f), nu [m^2/s], f [m/s^2]."""
    i = wp.tid()
    u_star[i] = u[i] + (laplacian_at(i, x, re, nbr, count, n0, lam, u) * nu + force) * dt


@wp.kernel
def pressure_rhs(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                 nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                 n0: wp.array(dtype=wp.float64), u_star: wp.array(dtype=wp.vec2d),
                 rho_over_dt: wp.float64, div: wp.array(dtype=wp.float64),
                 rhs: wp.array(dtype=wp.float64)):
    """Right side of eq. 9 [Pa/m^2]: rho/dt <div u*>; the divergence itself is kept too."""
    i = wp.tid()
    d = divergence_at(i, x, re, nbr, count, n0, u_star)
    div[i] = d
    rhs[i] = rho_over_dt * d


@wp.kernel
def pressure_matrix(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                    nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                    n0: wp.array(dtype=wp.float64), lam: wp.array(dtype=wp.float64),
                    column: wp.array(dtype=wp.int32), rows: wp.array(dtype=wp.int32),
                    cols: wp.array(dtype=wp.int32), vals: wp.array(dtype=wp.float64)):
    """Triplets of the left side of eq. 9, the Laplacian eq. 5 [1/m^2], one row per real node.

    Row i holds width + 1 slots: slot 0 the diagonal -sum_j c_ij, slot k + 1 the coefficient
    c_ij = 2d w_ij / (lambda_i n0_i) in column ``column[j]`` (a ghost's column is its source
    node, which folds the Neumann and periodic conditions into the matrix). Unused slots are
    zero-valued entries on the diagonal; duplicates are summed by the CSR build.
    """
    i = wp.tid()
    width = nbr.shape[1]
    base = i * (width + 1)
    scale = TWO * DIM / (lam[i] * n0[i])
    diag = ZERO
    for k in range(width):
        slot = base + 1 + k
        rows[slot] = wp.int32(i)
        if k < count[i]:
            j = nbr[i, k]
            c = scale * weight(wp.length(x[j] - x[i]), re[i])
            cols[slot] = column[j]
            vals[slot] = c
            diag -= c
        else:
            cols[slot] = wp.int32(i)
            vals[slot] = ZERO
    rows[base] = wp.int32(i)
    cols[base] = wp.int32(i)
    vals[base] = diag


@wp.kernel
def projection(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
               nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
               n0: wp.array(dtype=wp.float64), p: wp.array(dtype=wp.float64),
               u_star: wp.array(dtype=wp.vec2d), dt_over_rho: wp.float64,
               u_new: wp.array(dtype=wp.vec2d)):
    """Eq. 8: u** = u* - dt/rho <grad P>, with P [Pa], rho [kg/m^3], dt [s]."""
    i = wp.tid()
    u_new[i] = u_star[i] - gradient_at(i, x, re, nbr, count, n0, p) * dt_over_rho


# --------------------------------------------------------------------------------------------
# Lagrangian move with box walls and periodic boundaries (sec. 4 and 6, step 5)
# --------------------------------------------------------------------------------------------
@wp.kernel
def advect_in_box(x: wp.array(dtype=wp.vec2d), u: wp.array(dtype=wp.vec2d), dt: wp.float64,
                  lo: wp.vec2d, hi: wp.vec2d, periodic_x: int, periodic_y: int,
                  x_new: wp.array(dtype=wp.vec2d), u_new: wp.array(dtype=wp.vec2d)):
    """Move real particles by dt u [m]; a wall is an elastic reflector (sec. 4).

    A particle that crosses a wall is reflected back across it and its normal velocity is
    reversed (elastic collision); the no-slip condition is held by the ghost velocities. Across
    a periodic side a particle is not wrapped: the moved particles feed only the remap, and their
    periodic ghost images (built from these positions) already cover the other side.
    """
    i = wp.tid()
    p = x[i] + u[i] * dt
    v = u[i]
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
    x_new[i] = p
    u_new[i] = v


# --------------------------------------------------------------------------------------------
# Eulerian phase: moved particles -> fixed nodes (sec. 4 and 6, step 6)
# --------------------------------------------------------------------------------------------
@wp.kernel
def remap_shepard(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
                  u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
                  radius: wp.float64, contour: wp.array(dtype=wp.vec2d),
                  near: wp.array(dtype=wp.int32), u_nodes: wp.array(dtype=wp.vec2d)):
    """Shepard interpolation (partition of unity), the paper's remap: u_i = sum w u_j / sum w.

    Weights are eq. 2 with the remap radius [m]. It adds a numerical viscosity of about
    0.24 h^2/dt when applied every step. For a node with ``near[i] = 1`` a sample whose
    segment to the node crosses the (closed) ``contour`` is left out; a fluid-only run passes
    an empty contour.
    """
    i = wp.tid()
    xi = nodes[i]
    sw = ZERO
    su = wp.vec2d(ZERO, ZERO)
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        w = remap_weight(xi, moved[j], radius, contour, near[i])
        sw += w
        su += u_moved[j] * w
    u_nodes[i] = su / sw


@wp.func
def remap_weight(xi: wp.vec2d, xj: wp.vec2d, radius: wp.float64,
                 contour: wp.array(dtype=wp.vec2d), near: int) -> wp.float64:
    """Eq. 2 weight of sample xj for node xi, zero when the contour hides it (near = 1)."""
    w = weight(wp.length(xj - xi), radius)
    if w > ZERO and near == 1:
        if crosses_contour(xi, xj, contour):
            w = ZERO
    return w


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


@wp.kernel
def remap_mls2(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
               u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
               radius: wp.float64, contour: wp.array(dtype=wp.vec2d),
               near: wp.array(dtype=wp.int32), u_nodes: wp.array(dtype=wp.vec2d)):
    """Quadratic moving least squares remap, the default: fit a + b.d + d^T C d to the moved
    particles' velocity (weights eq. 2 with the remap radius [m]) and take its value at the node.

    Exact for quadratic fields, so it adds no numerical viscosity at leading order. The fit is
    done relative to the particles' weighted mean velocity, which keeps its round-off small.
    Samples hidden by the contour are left out as in remap_shepard. A node whose samples
    cannot determine a quadratic keeps their weighted mean (Shepard's value). Beside a body
    (near = 1) the fitted value is limited, component by component, to the range of its
    samples: a one-sided fit by the wall can overshoot (by the margin's tip, a node reached
    three times its neighbours' speed after 23 cycles of aurelia and stopped the run).
    """
    i = wp.tid()
    xi = nodes[i]
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001)
    sw = ZERO
    mean = wp.vec2d(ZERO, ZERO)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        w = remap_weight(xi, moved[j], radius, contour, near[i])
        sw += w
        mean += u_moved[j] * w
    mean = mean / sw
    m = mat66d()
    bx = vec6d()
    by = vec6d()
    inv_r = ONE / radius
    lo = wp.vec2d(wp.float64(1.0e300), wp.float64(1.0e300))
    hi = wp.vec2d(wp.float64(-1.0e300), wp.float64(-1.0e300))
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001)
    while wp.hash_grid_query_next(q, j):
        d = moved[j] - xi
        w = remap_weight(xi, moved[j], radius, contour, near[i])
        if w > ZERO:
            lo = wp.vec2d(wp.min(lo[0], u_moved[j][0]), wp.min(lo[1], u_moved[j][1]))
            hi = wp.vec2d(wp.max(hi[0], u_moved[j][0]), wp.max(hi[1], u_moved[j][1]))
            p = quadratic_basis(d * inv_r)
            m += wp.outer(p, p) * w
            du = u_moved[j] - mean
            bx += p * (w * du[0])
            by += p * (w * du[1])
    # A node whose samples cannot fix a quadratic (too few, or all on a line, as beside a body)
    # keeps the weighted mean, Shepard's value: the smallest pivot of the fit, relative to its
    # diagonal entry, must exceed 1e-10.
    l = cholesky6(m)
    for c in range(6):
        if l[c, c] * l[c, c] <= wp.float64(1.0e-10) * m[c, c]:
            u_nodes[i] = mean
            return
    ax = cholesky_solve6(l, bx)
    ay = cholesky_solve6(l, by)
    fit = mean + wp.vec2d(ax[0], ay[0])
    if near[i] == 1:
        fit = wp.vec2d(wp.clamp(fit[0], lo[0], hi[0]), wp.clamp(fit[1], lo[1], hi[1]))
    u_nodes[i] = fit


# --------------------------------------------------------------------------------------------
# Diagnostics
# --------------------------------------------------------------------------------------------
@wp.kernel
def step_diagnostics(u: wp.array(dtype=wp.vec2d), div_before: wp.array(dtype=wp.float64),
                     div_after: wp.array(dtype=wp.float64), active: wp.array(dtype=wp.int32),
                     cell_area: wp.float64, rho: wp.float64, out: wp.array(dtype=wp.float64)):
    """out[0] += kinetic energy 1/2 rho |u|^2 dA [J/m]; out[1..3] max |u|, |div u*|, |div u**|."""
    i = wp.tid()
    if active[i] == 0:
        return
    v = u[i]
    wp.atomic_add(out, 0, HALF * rho * wp.dot(v, v) * cell_area)
    wp.atomic_max(out, 1, wp.length(v))
    wp.atomic_max(out, 2, wp.abs(div_before[i]))
    wp.atomic_max(out, 3, wp.abs(div_after[i]))
