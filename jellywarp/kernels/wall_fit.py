"""Warp kernels of method.pressure_rows = "fit" (issue 18, item 2): eq. 9's row at a water node
whose support a body cuts is the Laplacian of a weighted least-squares quadratic through its
kept neighbours and the wall's Neumann condition at the wall elements that see it, and the wall
pressure that pushes the body is read from the same fits at the wall. Conventions:
kernels/bell.py.

Node i's fit, offsets in spacings r = (x - x_i) / h:

    P(x) = P_i + c.q(r),  q = (r_x, r_y, r_x^2 / 2, r_x r_y, r_y^2 / 2),
    c = M^-1 (sum_j w_ij q_j (P_j - P_i) + sum_e w_ie m_e h g_e),
    M = sum_j w_ij q_j q_j^T + sum_e w_ie m_e m_e^T,

over its kept real neighbours j (eq. 2's weight w_ij) and the wall elements e whose stencils
hold it (m_e = h n_e.grad q at r_e, the basis' normal derivative; w_ie eq. 2's weight at the
element times ds_e / h; g_e = dP/dn there, below). Its Laplacian
(c_2 + c_4) / h^2 = sum_j alpha_ij (P_j - P_i) + sum_e beta_ie g_e is exact for quadratic
fields: alpha goes into eq. 9's matrix (the row keeps its pattern, the node's neighbours),
beta g onto its right side, P_a's and P_b's parts apart (P = P_a + V P_b). The host prototype
with the same rows (tools/near_wall_fit.py) gave the added mass at second order.

The same nodes' divergence (eq. 9's right side) and gradient (eq. 8) come from fits too:
<div u*> is the trace of u*'s weighted linear least-squares gradient over the kept real
neighbours; the wall's Neumann data is the projection's, g_e = rho/dt (u*_e - W_e).n_e, with
u*_e the water's u* at the wall (each stencil node's linear fit extrapolated to the element,
their Shepard average) and W_e = w_e + V e_y the wall's velocity over the step, so that the
projection leaves u**.n = W.n at the wall (struck from rest, u* = 0, it gives the added mass's
impulse); <grad P> = (c_0, c_1) / h of the pressure's fit above, its wall data at the body's
new velocity V (P = P_a + V P_b)."""

import warp as wp

from .bell import Body, BodyParams, Stroke, Wall, place_of, stroke_row
from .bell_coupling import push_wall_pressure
from .fluid import flag
from .layout import BODY_MODULE, FAULT_STENCIL, HALF, RUNNING, ZERO
from .operators import is_active, pair_kept, weight
from .structs import Grid, Pattern, Presence, Progress

FIT = 5                                        # the fit's unknowns
PACKED = 15                                    # its symmetric 5 x 5 matrices, packed
mat55d = wp.types.matrix(shape=(5, 5), dtype=wp.float64)
vec5d = wp.types.vector(length=5, dtype=wp.float64)
FLAT = wp.constant(wp.float64(1.0e-12))        # a pivot below this times M's largest: no fit


@wp.struct
class WallFit:
    """This step's fits at the nodes beside a body's wall."""

    m: wp.array3d(dtype=wp.float64)        # (B, N, 15) M, packed, then M^-1
    row: wp.array2d(dtype=wp.int32)        # (B, N) 0 none, 1 a fit, 2 its eq. 9 row is the fit
    wall_a: wp.array3d(dtype=wp.float64)   # (B, N, 5) sum_e w_ie m_e h g_e, V-free [Pa]
    wall_b: wp.array3d(dtype=wp.float64)   # (B, N, 5) the same per unit V [Pa s/m]
    grad_u: wp.array3d(dtype=wp.float64)   # (B, N, 4) u*'s linear fit: du_x/dx, du_x/dy,
                                           # du_y/dx, du_y/dy [1/s]


@wp.func
def packed(a: int, b: int) -> int:
    """Slot of entry (a, b) of a packed symmetric 5 x 5 matrix."""
    lo = wp.min(a, b)
    return lo * FIT - lo * (lo - 1) // 2 + wp.max(a, b) - lo


@wp.func
def basis(r: wp.vec2d) -> vec5d:
    """q(r), the quadratic basis without its constant, r in spacings."""
    return vec5d(r[0], r[1], HALF * r[0] * r[0], r[0] * r[1], HALF * r[1] * r[1])


@wp.func
def normal_basis(n: wp.vec2d, r: wp.vec2d) -> vec5d:
    """m = h n.grad q at r [spacings]."""
    return vec5d(n[0], n[1], n[0] * r[0], n[0] * r[1] + n[1] * r[0], n[1] * r[1])


@wp.func
def wall_weight(d: wp.vec2d, re: wp.float64, ds: wp.float64, h: wp.float64) -> wp.float64:
    """w_ie: eq. 2's weight of a wall element d [m] from the node, times its length ds / h."""
    return weight(wp.length(d), re) * ds / h


@wp.func
def load(fit: WallFit, b: int, i: int) -> mat55d:
    a = mat55d()
    for r in range(FIT):
        for c in range(FIT):
            a[r, c] = fit.m[b, i, packed(r, c)]
    return a


@wp.func
def laplacian_row(fit: WallFit, b: int, i: int, h: wp.float64) -> vec5d:
    """t with the fit's Laplacian = t.(M c's right side): M^-1's columns 2 and 4 over h^2."""
    t = vec5d()
    for r in range(FIT):
        t[r] = (fit.m[b, i, packed(r, 2)] + fit.m[b, i, packed(r, 4)]) / (h * h)
    return t


@wp.kernel(module=BODY_MODULE)
def fit_wall_moments(wall: Wall, stroke: Stroke, body: Body, params: BodyParams,
                     x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                     progress: Progress, fit: WallFit):
    """The wall's share of M at the nodes of element e's stencil, w_ie m_e m_e^T; each such
    node gets a fit (the wall pressure is read from it)."""
    step = progress.step
    b, e = wp.tid()
    if progress.status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    xe = stroke.wall_x[b, row, e] + place_of(body, b)
    n = stroke.wall_n[b, row, e]
    h = params.h
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        d = xe - x[i]
        w = wall_weight(d, re[i], stroke.wall_ds[b, row, e], h)
        m = normal_basis(n, d / h)
        for r in range(FIT):
            for c in range(r, FIT):
                wp.atomic_add(fit.m, b, i, packed(r, c), w * m[r] * m[c])
        fit.row[b, i] = 1


@wp.kernel(module=BODY_MODULE)
def fit_invert(grid: Grid, presence: Presence, params: BodyParams, progress: Progress,
               fit: WallFit):
    """Node i's fit completed with its kept real neighbours and inverted (Gauss-Jordan; M is
    symmetric positive definite): at a water node with a cut pair (its eq. 9 row is the fit,
    row 2) or in a wall stencil (row 1). A fit too flat to invert is a fault (value: i)."""
    b, i = wp.tid()
    if progress.status[b] != RUNNING:
        return
    if not is_active(presence.active, b, i):
        return
    x = grid.x
    n_real = presence.active.shape[1]
    for k in range(grid.count[i]):
        if not pair_kept(presence.cut, b, i, k):
            fit.row[b, i] = 2
    if fit.row[b, i] == 0:
        return
    a = load(fit, b, i)
    h = params.h
    for k in range(grid.count[i]):
        j = grid.nbr[i, k]
        if pair_kept(presence.cut, b, i, k) and j < n_real:
            d = x[j] - x[i]
            q = basis(d / h)
            a += wp.outer(q, q) * weight(wp.length(d), grid.re[i])
    largest = ZERO
    for r in range(FIT):
        largest = wp.max(largest, a[r, r])
    inv = wp.identity(n=5, dtype=wp.float64)
    for k in range(FIT):
        pivot = a[k, k]
        if not pivot > FLAT * largest:
            flag(progress.fault, progress.fault_value, b, FAULT_STENCIL, wp.float64(i))
            return
        for c in range(FIT):
            a[k, c] = a[k, c] / pivot
            inv[k, c] = inv[k, c] / pivot
        for r in range(FIT):
            if r != k:
                f = a[r, k]
                for c in range(FIT):
                    a[r, c] = a[r, c] - f * a[k, c]
                    inv[r, c] = inv[r, c] - f * inv[k, c]
    for r in range(FIT):
        for c in range(r, FIT):
            fit.m[b, i, packed(r, c)] = HALF * (inv[r, c] + inv[c, r])


@wp.kernel(module=BODY_MODULE)
def fit_matrix(grid: Grid, presence: Presence, pattern: Pattern, params: BodyParams,
               fit: WallFit, status: wp.array(dtype=wp.int32),
               values: wp.array2d(dtype=wp.float64)):
    """Eq. 9's row of a fit node (row 2): alpha_ij = w_ij t.q_j at its kept real neighbours,
    -sum_j alpha_ij on the diagonal, zeros elsewhere; the border's level stays."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if fit.row[b, i] != 2:
        return
    for s in range(pattern.row_start[i], pattern.row_start[i + 1] - 1):
        values[b, s] = ZERO
    x = grid.x
    h = params.h
    n_real = presence.active.shape[1]
    t = laplacian_row(fit, b, i, h)
    diag = ZERO
    for k in range(grid.count[i]):
        j = grid.nbr[i, k]
        if pair_kept(presence.cut, b, i, k) and j < n_real:
            d = x[j] - x[i]
            alpha = weight(wp.length(d), grid.re[i]) * wp.dot(t, basis(d / h))
            values[b, pattern.pair_slot[i, k]] += alpha
            diag -= alpha
    values[b, pattern.diag_slot[i]] += diag


@wp.kernel(module=BODY_MODULE)
def fit_divergence(grid: Grid, presence: Presence, params: BodyParams, progress: Progress,
                   fit: WallFit, u_star: wp.array2d(dtype=wp.vec2d),
                   div: wp.array2d(dtype=wp.float64), rhs_a: wp.array2d(dtype=wp.float64)):
    """u*'s linear fit at every fit node, G = (sum_j w_ij (u*_j - u*_i) r_j^T) (sum_j w_ij r_j
    r_j^T)^-1 over its kept real neighbours (r_j = x_j - x_i); at a fit row <div u*> = tr G,
    kept in div, and its right side before the wall's share, rho/dt <div u*> (the cut pairs'
    hydrostatic completion of eq. 9's MPS row does not belong to the fit's)."""
    b, i = wp.tid()
    if progress.status[b] != RUNNING:
        return
    if fit.row[b, i] == 0:
        return
    x = grid.x
    n_real = presence.active.shape[1]
    moments = wp.mat22d()
    sums = wp.mat22d()
    ui = u_star[b, i]
    for k in range(grid.count[i]):
        j = grid.nbr[i, k]
        if pair_kept(presence.cut, b, i, k) and j < n_real:
            d = x[j] - x[i]
            w = weight(wp.length(d), grid.re[i])
            moments += wp.outer(d, d) * w
            sums += wp.outer(u_star[b, j] - ui, d) * w
    g = sums @ wp.inverse(moments)
    fit.grad_u[b, i, 0] = g[0, 0]
    fit.grad_u[b, i, 1] = g[0, 1]
    fit.grad_u[b, i, 2] = g[1, 0]
    fit.grad_u[b, i, 3] = g[1, 1]
    if fit.row[b, i] == 2:
        d_fit = g[0, 0] + g[1, 1]
        div[b, i] = d_fit
        rhs_a[b, i] = params.rho / progress.dt[b] * d_fit


@wp.kernel(module=BODY_MODULE)
def fit_source(wall: Wall, stroke: Stroke, body: Body, params: BodyParams,
               x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64), progress: Progress,
               fit: WallFit, u_star: wp.array2d(dtype=wp.vec2d),
               rhs_a: wp.array2d(dtype=wp.float64), rhs_b: wp.array2d(dtype=wp.float64)):
    """Element e's Neumann data g_e = rho/dt (u*_e - W_e).n_e (module docstring; its V-free
    part and its part per unit V, -rho/dt n_y, kept in wall.dpdn_a/_b) into the fits of its
    stencil's nodes (wall_a, wall_b: w m h g) and, at fit rows, into eq. 9's right sides:
    -beta_ie g_e, beta_ie = w_ie h t_i.m_e."""
    step = progress.step
    dt = progress.dt
    b, e = wp.tid()
    if progress.status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    xe = stroke.wall_x[b, row, e] + place_of(body, b)
    n = stroke.wall_n[b, row, e]
    h = params.h
    ue = wp.vec2d(ZERO, ZERO)
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        d = xe - x[i]
        grad = wp.mat22d(fit.grad_u[b, i, 0], fit.grad_u[b, i, 1], fit.grad_u[b, i, 2],
                         fit.grad_u[b, i, 3])
        ue += (u_star[b, i] + grad @ d) * wall.psi[b, e, s]
    ga = params.rho / dt[b] * wp.dot(ue - stroke.wall_v[b, row, e], n)
    gb = -params.rho / dt[b] * n[1]
    wall.dpdn_a[b, e] = ga
    wall.dpdn_b[b, e] = gb
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        d = xe - x[i]
        w = wall_weight(d, re[i], stroke.wall_ds[b, row, e], h)
        m = normal_basis(n, d / h) * (w * h)
        for r in range(FIT):
            wp.atomic_add(fit.wall_a, b, i, r, m[r] * ga)
            wp.atomic_add(fit.wall_b, b, i, r, m[r] * gb)
        if fit.row[b, i] == 2:
            beta = wp.dot(laplacian_row(fit, b, i, h), m)
            wp.atomic_add(rhs_a, b, i, -beta * ga)
            wp.atomic_add(rhs_b, b, i, -beta * gb)


@wp.func
def fit_at(grid: Grid, presence: Presence, fit: WallFit, p: wp.array2d(dtype=wp.float64),
           wall_part: wp.array3d(dtype=wp.float64), h: wp.float64, b: int, i: int,
           r: wp.vec2d) -> wp.float64:
    """Node i's fit of pressure p (its wall data ``wall_part``) at offset r [spacings]."""
    x = grid.x
    n_real = presence.active.shape[1]
    rhs = vec5d()
    for c in range(FIT):
        rhs[c] = wall_part[b, i, c]
    for k in range(grid.count[i]):
        j = grid.nbr[i, k]
        if pair_kept(presence.cut, b, i, k) and j < n_real:
            d = x[j] - x[i]
            rhs += basis(d / h) * (weight(wp.length(d), grid.re[i]) * (p[b, j] - p[b, i]))
    return p[b, i] + wp.dot(basis(r), load(fit, b, i) @ rhs)


@wp.kernel(module=BODY_MODULE)
def fit_wall_pressure(grid: Grid, presence: Presence, wall: Wall, fit: WallFit,
                      p_a: wp.array2d(dtype=wp.float64), p_b: wp.array2d(dtype=wp.float64),
                      stroke: Stroke, body: Body, params: BodyParams, progress: Progress,
                      acc: wp.array2d(dtype=wp.float64)):
    """P_a and P_b at wall element e read from its stencil nodes' fits at the element (their
    Shepard average), and the y force -P_e n_y ds_e [N/m] of each summed over creature b's
    wall (as wall_pressure_force, which the fit rows replace)."""
    b, e = wp.tid()
    if progress.status[b] != RUNNING:
        return
    row = stroke_row(stroke, progress.step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    xe = stroke.wall_x[b, row, e] + place_of(body, b)
    h = params.h
    pa = ZERO
    pb = ZERO
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        r = (xe - grid.x[i]) / h
        pa += wall.psi[b, e, s] * fit_at(grid, presence, fit, p_a, fit.wall_a, h, b, i, r)
        pb += wall.psi[b, e, s] * fit_at(grid, presence, fit, p_b, fit.wall_b, h, b, i, r)
    push_wall_pressure(wall, stroke, body, acc, b, e, row, pa, pb)


@wp.kernel(module=BODY_MODULE)
def fit_projection(grid: Grid, presence: Presence, params: BodyParams, progress: Progress,
                   fit: WallFit, p: wp.array2d(dtype=wp.float64), body: Body,
                   u_star: wp.array2d(dtype=wp.vec2d), u_new: wp.array2d(dtype=wp.vec2d)):
    """Eq. 8 at a fit row with the pressure fit's gradient, u** = u* - dt/rho (c_0, c_1) / h,
    its wall data at the body's new velocity V (P = P_a + V P_b)."""
    b, i = wp.tid()
    if progress.status[b] != RUNNING:
        return
    if fit.row[b, i] != 2:
        return
    x = grid.x
    h = params.h
    n_real = presence.active.shape[1]
    v = body.v_pressure[b]
    rhs = vec5d()
    for c in range(FIT):
        rhs[c] = fit.wall_a[b, i, c] + v * fit.wall_b[b, i, c]
    for k in range(grid.count[i]):
        j = grid.nbr[i, k]
        if pair_kept(presence.cut, b, i, k) and j < n_real:
            d = x[j] - x[i]
            rhs += basis(d / h) * (weight(wp.length(d), grid.re[i]) * (p[b, j] - p[b, i]))
    coef = load(fit, b, i) @ rhs
    u_new[b, i] = u_star[b, i] - wp.vec2d(coef[0], coef[1]) * (progress.dt[b] / (params.rho * h))
