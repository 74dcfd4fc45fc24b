"""Warp kernels of the bell's geometry against the node grid (paper sec. 4; DESIGN.md, step 8).

The contour is a closed polygon of M vertices (float64 ``vec2d``, counter-clockwise), edge k
running from vertex k to vertex (k + 1) mod M. These kernels only classify and prune; they
allocate nothing and import nothing of jellywarp.
"""

import warp as wp

from .fluid import weight
from .geometry import crosses_contour, distance_to_segment, winding_number

ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))


@wp.kernel
def classify_nodes(x: wp.array(dtype=wp.vec2d), contour: wp.array(dtype=wp.vec2d),
                   margin: wp.float64, active: wp.array(dtype=wp.int32),
                   distance: wp.array(dtype=wp.float64)):
    """Node i is fluid (active = 1) unless it lies inside the contour (winding number != 0) or
    within ``margin`` [m] of it (MPS operators are singular for close pairs); ``distance`` is
    the distance to the contour [m]."""
    i = wp.tid()
    p = x[i]
    m = contour.shape[0]
    dmin = wp.float64(1.0e300)
    for k in range(m):
        dmin = wp.min(dmin, distance_to_segment(p, contour[k], contour[(k + 1) % m]))
    distance[i] = dmin
    if winding_number(p, contour) != 0 or dmin < margin:
        active[i] = 0
    else:
        active[i] = 1


@wp.kernel
def prune_crossing_pairs(x: wp.array(dtype=wp.vec2d), contour: wp.array(dtype=wp.vec2d),
                         reach: wp.float64, distance: wp.array(dtype=wp.float64),
                         active: wp.array(dtype=wp.int32), nbr: wp.array2d(dtype=wp.int32),
                         count: wp.array(dtype=wp.int32)):
    """Keep in node i's neighbour list only active points j whose segment x_i x_j crosses no
    contour edge, so no operator pair reaches through the bell; an inactive node keeps none.
    ``active`` covers real and ghost points. Nodes farther than ``reach`` [m] (at least the
    largest r_e plus the inactive margin) from the contour can have no such pair and are
    skipped. Order is kept."""
    i = wp.tid()
    if active[i] == 0:
        count[i] = wp.int32(0)
        return
    if distance[i] > reach:
        return
    kept = int(0)
    for k in range(count[i]):
        j = nbr[i, k]
        if active[j] == 1 and not crosses_contour(x[i], x[j], contour):
            nbr[i, kept] = j
            kept += 1
    count[i] = wp.int32(kept)


@wp.kernel
def wall_stencil(grid: wp.uint64, grid_points: wp.array(dtype=wp.vec3),
                 x: wp.array(dtype=wp.vec2d), active: wp.array(dtype=wp.int32),
                 num_real: int, contour: wp.array(dtype=wp.vec2d),
                 wall: wp.array(dtype=wp.vec2d), normal: wp.array(dtype=wp.vec2d),
                 radius: wp.float64, index: wp.array2d(dtype=wp.int32),
                 weight_out: wp.array2d(dtype=wp.float64), count: wp.array(dtype=wp.int32)):
    """Interpolation stencil of wall point k (on the contour, outward normal n_k): the active
    real nodes i within ``radius`` [m] that see it from the water side (the segment from x_i to
    x_k + 1e-6 radius n_k crosses no edge), weighted by eq. 2 and normalised to sum to one.

    The same weights psi_ik carry node pressures to the wall (P_k = sum_i psi_ik P_i) and wall
    fluxes to the nodes (their adjoint), so the pressure's work on the bell and the volume the
    bell displaces are one and the same sum (see wall_pressure and scatter_wall_flux).
    """
    k = wp.tid()
    xk = wall[k]
    seen = xk + normal[k] * (radius * wp.float64(1.0e-6))
    width = index.shape[1]
    n = int(0)
    total = ZERO
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xk[0]), wp.float32(xk[1]), 0.0),
                           wp.float32(radius) * 1.001)
    i = int(0)
    while wp.hash_grid_query_next(q, i):
        if i < num_real and n < width:
            if active[i] == 1:
                d = wp.length(x[i] - xk)
                if d < radius:
                    if not crosses_contour(x[i], seen, contour):
                        w = weight(d, radius)
                        index[k, n] = wp.int32(i)
                        weight_out[k, n] = w
                        total += w
                        n += 1
    for s in range(n):
        weight_out[k, s] = weight_out[k, s] / total
    count[k] = wp.int32(n)


@wp.kernel
def wall_pressure(index: wp.array2d(dtype=wp.int32), psi: wp.array2d(dtype=wp.float64),
                  count: wp.array(dtype=wp.int32), p: wp.array(dtype=wp.float64),
                  p_wall: wp.array(dtype=wp.float64)):
    """Pressure at wall point k [Pa]: P_k = sum_i psi_ik P_i."""
    k = wp.tid()
    s = ZERO
    for n in range(count[k]):
        s += psi[k, n] * p[index[k, n]]
    p_wall[k] = s


@wp.kernel
def wall_flux(index: wp.array2d(dtype=wp.int32), psi: wp.array2d(dtype=wp.float64),
              count: wp.array(dtype=wp.int32), u: wp.array(dtype=wp.vec2d),
              wall_velocity: wp.array(dtype=wp.vec2d), normal: wp.array(dtype=wp.vec2d),
              ds: wp.array(dtype=wp.float64), flux: wp.array(dtype=wp.float64)):
    """Volume flux [m^2/s] the MPS divergence misses at wall element k: (u_k - W_k).n_k ds_k,
    u_k = sum_i psi_ik u_i the water's velocity there, W_k the wall's (sec. 4). Scattered to
    the nodes it turns the divergence of the cut stencils into a balance over the wet volume."""
    k = wp.tid()
    uk = wp.vec2d(ZERO, ZERO)
    for n in range(count[k]):
        uk += u[index[k, n]] * psi[k, n]
    flux[k] = wp.dot(uk - wall_velocity[k], normal[k]) * ds[k]


@wp.kernel
def scatter_wall_flux(index: wp.array2d(dtype=wp.int32), psi: wp.array2d(dtype=wp.float64),
                      count: wp.array(dtype=wp.int32), flux: wp.array(dtype=wp.float64),
                      cell_area: wp.float64, source: wp.array(dtype=wp.float64)):
    """Adjoint of wall_pressure: node i gains sum_k psi_ik flux_k / A [1/s], flux_k [m^2/s] the
    volume flux through wall element k (e.g. (u* - W).n ds), A the node's cell area [m^2]."""
    k = wp.tid()
    for n in range(count[k]):
        wp.atomic_add(source, index[k, n], psi[k, n] * flux[k] / cell_area)


@wp.kernel
def reflect_off_contour(x: wp.array(dtype=wp.vec2d), u: wp.array(dtype=wp.vec2d),
                        contour: wp.array(dtype=wp.vec2d),
                        edge_velocity: wp.array(dtype=wp.vec2d),
                        reflected: wp.array(dtype=wp.int32)):
    """Elastic collision with the bell (sec. 4): a moved particle that ended inside the contour
    is mirrored across the nearest edge k, and its velocity relative to that edge (moving at
    ``edge_velocity[k]`` [m/s]) has its normal component reversed. A mirror image that is still
    inside (a concave corner) is put just outside the nearest point instead. ``reflected[0]``
    counts the particles reflected."""
    i = wp.tid()
    p = x[i]
    if winding_number(p, contour) == 0:
        return
    wp.atomic_add(reflected, 0, 1)
    m = contour.shape[0]
    best = wp.float64(1.0e300)
    c = p
    n = wp.vec2d(ZERO, ZERO)
    nearest = int(0)
    for k in range(m):
        a = contour[k]
        b = contour[(k + 1) % m]
        d = distance_to_segment(p, a, b)
        if d < best:
            best = d
            ab = b - a
            t = wp.clamp(wp.dot(p - a, ab) / wp.dot(ab, ab), ZERO, ONE)
            c = a + ab * t
            n = wp.normalize(wp.vec2d(ab[1], -ab[0]))
            nearest = k
    q = p + n * (wp.float64(2.0) * wp.dot(c - p, n))
    if winding_number(q, contour) != 0:
        q = c + n * wp.float64(1.0e-9)
    v = u[i] - edge_velocity[nearest]
    u[i] = u[i] - n * (wp.float64(2.0) * wp.min(wp.dot(v, n), ZERO))
    x[i] = q


@wp.kernel
def hide_inactive(active: wp.array(dtype=wp.int32), x: wp.array(dtype=wp.vec2d)):
    """Inactive nodes carry no water: their moved particle is sent far away from every node."""
    i = wp.tid()
    if active[i] == 0:
        x[i] = wp.vec2d(wp.float64(1.0e9), wp.float64(1.0e9))


@wp.kernel
def set_inactive_velocity(active: wp.array(dtype=wp.int32), velocity: wp.vec2d,
                          u: wp.array(dtype=wp.vec2d)):
    """Nodes under the bell move with it [m/s]."""
    i = wp.tid()
    if active[i] == 0:
        u[i] = velocity


@wp.func
def weight_gradient(d: wp.vec2d, re: wp.float64) -> wp.vec2d:
    """Gradient of eq. 2 with respect to the point it is taken at, d = x_k - x_j [1/m]."""
    r = wp.length(d)
    s = wp.float64(2.0) * r / re
    if r == ZERO or s >= wp.float64(2.0):
        return wp.vec2d(ZERO, ZERO)
    if s < ONE:
        dw = wp.float64(-8.0) * r / (re * re)
    else:
        dw = wp.float64(4.0) / re * (s - wp.float64(2.0))
    return d * (dw / r)


@wp.kernel
def paper_wall_force(index: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                     x: wp.array(dtype=wp.vec2d), u: wp.array(dtype=wp.vec2d),
                     p: wp.array(dtype=wp.float64), wall: wp.array(dtype=wp.vec2d),
                     normal: wp.array(dtype=wp.vec2d),
                     wall_velocity: wp.array(dtype=wp.vec2d), p_wall: wp.array(dtype=wp.float64),
                     ds: wp.array(dtype=wp.float64), re: wp.float64, h: wp.float64,
                     rho: wp.float64, c: wp.float64, f_press: wp.array(dtype=wp.vec2d),
                     f_vis: wp.array(dtype=wp.vec2d)):
    """Force of the water on wall particle k [N/m], eqs. 10-12, with the wall stencil's nodes j:

        f_press = -m_k sum_j (p_k + p_j) / (2 rho n0) grad_k w_kj
        f_vis   = -m_k sum_j Pi_kj / n0 grad_k w_kj,   Pi = -c mu + 2 mu^2 (mu < 0), else 0,
        mu = r_e v_kj.r_kj / (r_kj^2 + 0.01 r_e^2),    v_kj = v_k - u_j,  r_kj = x_k - x_j,

    SPH sums with particle volume h^2 and the kernel normalised on the lattice (w / (n0 h^2));
    rho-bar = rho (one density). The paper leaves the wall particle's mass open: m_k =
    rho n0 h^2 ds_k / (2 r_e) makes a uniform pressure on a flat wall push with p ds (the
    half-plane integral of grad w is 2 r_e in the continuum), and n0 then cancels. Two
    departures from the letter of eqs. 10-12: (p_k + p_j)/2 = p_k + (p_j - p_k)/2, and the
    p_k part's one-sided sum is replaced by its continuum value, -p_k n_k ds_k, so the force
    does not depend on the pressure's (arbitrary) level off the lattice's symmetry points; and
    Pi is Monaghan's -c mu + 2 mu^2 (the paper prints -(c mu + 2 mu^2), which would pull
    approaching bodies together)."""
    k = wp.tid()
    scale = h * h * ds[k] / (wp.float64(2.0) * re)
    fp = wp.vec2d(ZERO, ZERO)
    fv = wp.vec2d(ZERO, ZERO)
    for n in range(count[k]):
        j = index[k, n]
        rkj = wall[k] - x[j]
        g = weight_gradient(rkj, re)
        fp -= g * (wp.float64(0.5) * (p[j] - p_wall[k]))
        mu = re * wp.dot(wall_velocity[k] - u[j], rkj) / (wp.dot(rkj, rkj)
                                                          + wp.float64(0.01) * re * re)
        if mu < ZERO:
            fv -= g * (rho * (-c * mu + wp.float64(2.0) * mu * mu))
    f_press[k] = fp * scale - normal[k] * (p_wall[k] * ds[k])
    f_vis[k] = fv * scale
