"""Warp kernels of the Eulerian phase (paper sec. 4 and 6, step 6): the moved particles (and a
body's wall samples) back onto the fixed nodes, by Shepard's partition of unity (the paper's)
or by quadratic moving least squares (the default). Beside a body a sample hidden from the node
by its contour is left out (kernels.structs.Presence after the move). Conventions:
kernels/fluid.py.
"""

import warp as wp

from .geometry import crosses_contour
from .layout import FAR, FLUID_MODULE, ONE, RUNNING, ZERO, carried_velocity
from .operators import is_active, weight
from .structs import Presence

mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)
vec6d = wp.types.vector(length=6, dtype=wp.float64)
vec15d = wp.types.vector(length=15, dtype=wp.float64)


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


@wp.kernel(module=FLUID_MODULE)
def remap_shepard(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
                  u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
                  radius: wp.float64, presence: Presence, status: wp.array(dtype=wp.int32),
                  u_nodes: wp.array2d(dtype=wp.vec2d)):
    """Shepard interpolation (partition of unity), the paper's remap: u_i = sum w u_j / sum w.

    Weights are eq. 2 with the remap radius [m]. It adds a numerical viscosity of about
    0.24 h^2/dt when applied every step. ``moved``/``u_moved`` are the flat samples of every
    creature, hashed with the creature as group, so a node queries only its own creature's. For
    a node within ``near_within`` of its body a sample whose segment to the node crosses the
    (closed) contour is left out; a fluid-only batch passes an empty Presence.
    """
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    xi = nodes[i]
    near = near_body(presence.distance, b, i, presence.near_within)
    sw = ZERO
    su = wp.vec2d(ZERO, ZERO)
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001, b)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        w = remap_weight(xi, moved[j], radius, presence.contour[b], near)
        sw += w
        su += u_moved[j] * w
    u_nodes[b, i] = su / sw


@wp.func
def moments4(d: wp.vec2d) -> vec15d:
    """The monomials of degree 4 or less of a scaled offset d = (x, y): 1, x, y, x^2, xy, y^2,
    x^3, x^2 y, x y^2, y^3, x^4, x^3 y, x^2 y^2, x y^3, y^4 (their first six are the quadratic
    basis; each entry of the fit's normal matrix is one of them)."""
    x = d[0]
    y = d[1]
    xx = x * x
    xy = x * y
    yy = y * y
    return vec15d(ONE, x, y, xx, xy, yy, xx * x, xx * y, xy * y, yy * y,
                  xx * xx, xx * xy, xx * yy, xy * yy, yy * yy)


@wp.func
def normal_matrix(s: vec15d) -> mat66d:
    """The quadratic fit's normal matrix sum w p p^T from the weighted moments s (moments4)."""
    return mat66d(s[0], s[1], s[2], s[3], s[4], s[5],
                  s[1], s[3], s[4], s[6], s[7], s[8],
                  s[2], s[4], s[5], s[7], s[8], s[9],
                  s[3], s[6], s[7], s[10], s[11], s[12],
                  s[4], s[7], s[8], s[11], s[12], s[13],
                  s[5], s[8], s[9], s[12], s[13], s[14])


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


@wp.kernel(module=FLUID_MODULE)
def remap_mls2(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
               u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
               radius: wp.float64, presence: Presence, status: wp.array(dtype=wp.int32),
               u_nodes: wp.array2d(dtype=wp.vec2d)):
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
    near = near_body(presence.distance, b, i, presence.near_within)
    body = presence.contour[b]
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001, b)
    su = wp.vec2d(ZERO, ZERO)
    ref = wp.vec2d(ZERO, ZERO)
    seen = bool(False)
    moments = vec15d()   # sum w x^a y^b, a + b <= 4: the normal matrix in 15 numbers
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
            su += uj * w
            lo = wp.vec2d(wp.min(lo[0], uj[0]), wp.min(lo[1], uj[1]))
            hi = wp.vec2d(wp.max(hi[0], uj[0]), wp.max(hi[1], uj[1]))
            wm = moments4((moved[j] - xi) * inv_r) * w
            moments += wm
            p = vec6d(wm[0], wm[1], wm[2], wm[3], wm[4], wm[5])   # w times the basis
            du = uj - ref
            bx += p * du[0]
            by += p * du[1]
    mean = su / moments[0]
    m = normal_matrix(moments)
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


@wp.kernel(module=FLUID_MODULE)
def rest_values(u_proj: wp.array2d(dtype=wp.vec2d), u_star: wp.array2d(dtype=wp.vec2d),
                walled_force: wp.vec2d, dt: wp.array(dtype=wp.float64), reflecting: int,
                step: wp.array(dtype=wp.int32), num_nodes: int, u_moved: wp.array2d(dtype=wp.vec2d),
                status: wp.array(dtype=wp.int32), u_rest: wp.array2d(dtype=wp.vec2d)):
    """method.remap = mls2_increment: the samples at rest carry what the moved ones carry,
    slot for slot: a node's (and a ghost's) carried velocity before any wall reflects it
    (layout.carried_velocity), a wall sample's the wall's new velocity (u_moved)."""
    b, j = wp.tid()
    if status[b] != RUNNING:
        return
    if j < num_nodes:
        u_rest[b, j] = carried_velocity(u_proj[b, j], u_star[b, j], walled_force, dt[b],
                                        reflecting, step[b])
    else:
        u_rest[b, j] = u_moved[b, j]


@wp.func
def sample_range(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
                 u_moved: wp.array(dtype=wp.vec2d), xi: wp.vec2d, radius: wp.float64,
                 contour: wp.array(dtype=wp.vec2d), near: bool, b: int) -> wp.mat22d:
    """The range, component by component, of the velocities of the samples node xi sees
    (remap_mls2's, those the contour hides left out ``near`` it): rows lo and hi."""
    lo = wp.vec2d(FAR, FAR)
    hi = wp.vec2d(-FAR, -FAR)
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xi[0]), wp.float32(xi[1]), 0.0),
                           wp.float32(radius) * 1.001, b)
    j = int(0)
    while wp.hash_grid_query_next(q, j):
        if remap_weight(xi, moved[j], radius, contour, near) > ZERO:
            uj = u_moved[j]
            lo = wp.vec2d(wp.min(lo[0], uj[0]), wp.min(lo[1], uj[1]))
            hi = wp.vec2d(wp.max(hi[0], uj[0]), wp.max(hi[1], uj[1]))
    return wp.mat22d(lo[0], lo[1], hi[0], hi[1])


@wp.kernel(module=FLUID_MODULE)
def remap_increment(grid: wp.uint64, moved: wp.array(dtype=wp.vec2d),
                    u_moved: wp.array(dtype=wp.vec2d), nodes: wp.array(dtype=wp.vec2d),
                    radius: wp.float64, u_rest: wp.array2d(dtype=wp.vec2d),
                    fit_rest: wp.array2d(dtype=wp.vec2d), now: Presence, after: Presence,
                    status: wp.array(dtype=wp.int32), u_nodes: wp.array2d(dtype=wp.vec2d)):
    """method.remap = mls2_increment: u_i = c_i + R(x moved)[c]_i - R(x at rest)[c]_i, c what
    the particles carry (rest_values). The quadratic fit R is not interpolating: applied to
    particles that did not move it still smooths, by the same amount every step whatever dt,
    a numerical viscosity of order h^2/dt where the field is not quadratic (next to a body).
    Only the fit's change by the move is kept, so particles at rest remap to themselves; where
    the field is quadratic both fits are exact and this is the plain remap. A node the body
    covers or uncovers in the step keeps the plain fit. The value is limited, component by
    component, to the range of the moved samples the node sees (as the plain fit is beside a
    body): where the field is not quadratic (a slip layer at a wall, a wake) the increment,
    unlimited, can overshoot every sample, and the next step's increment builds on it (at
    water's viscosity a node 0.4 h under aurelia_small's apex gained 15% a step in the remap
    until the run stopped; limited beside the body only, the same grew in its wake). Beside a
    cut body it is stable only with method.wall_gradient = closed (the cut gradient's
    projection amplifies modes by the wall, which the plain fit's smoothing damps), and it
    leaves the no-slip to the viscous pairs (method.wall_viscosity = pairs or extrapolated):
    the plain fit's pull toward the wall samples was it. ``grid``, ``moved``, ``u_moved`` and
    ``radius``: remap_mls2's."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if is_active(now.active, b, i) and is_active(after.active, b, i):
        value = u_rest[b, i] + (u_nodes[b, i] - fit_rest[b, i])
        near = near_body(after.distance, b, i, after.near_within)
        r = sample_range(grid, moved, u_moved, nodes[i], radius, after.contour[b], near, b)
        u_nodes[b, i] = wp.vec2d(wp.clamp(value[0], r[0, 0], r[1, 0]),
                                 wp.clamp(value[1], r[0, 1], r[1, 1]))
