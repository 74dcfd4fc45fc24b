"""Warp kernels of the implicit coupling of a body with the water (paper sec. 4): the wall
flux into eq. 9's right sides, the wall pressure force of P_a and P_b (or the water's
reaction), the body's implicit velocity, and the paper's explicit eqs. 10-12 force with the
body's move under it (the wall's viscous stress: kernels/wall_viscosity.py). Conventions:
kernels/bell.py."""

import warp as wp

from .bell import Body, BodyParams, Stroke, Wall, place_of, stroke_row
from .fluid import flag
from .layout import (ACC_FORCE_A, ACC_FORCE_B, ACC_PAPER_PRESSURE, ACC_PAPER_VISCOUS,
                     ACC_PRESSURE_X, ACC_VISCOUS_Y, BODY_MODULE, FAULT_ADDED_MASS, HALF, ONE,
                     RUNNING, TWO, ZERO, reflects_at)
from .operators import cut_hydrostatic_gradient, weight
from .structs import Grid, Presence, Progress


# --------------------------------------------------------------------------------------------
# The implicit coupling: wall flux, wall pressure, the body's velocity
# --------------------------------------------------------------------------------------------
@wp.func
def wall_dpdn(wall: Wall, stroke: Stroke, body: Body, params: BodyParams,
              step: wp.array(dtype=wp.int32), dt: wp.array(dtype=wp.float64), b: int, e: int,
              row: int):
    """The wall's Neumann condition at element e, dP/dn = rho (f - dW/dt).n_e [Pa/m] with
    dW/dt = (W_e - W_e^before) / dt, W = w_e + V e_y (f the whole body force: along a periodic
    axis the water falls with it and holds no hydrostatic pressure): its V-free part into
    wall.dpdn_a, its part per unit V, -rho/dt n_y, into wall.dpdn_b."""
    normal = stroke.wall_n[b, row, e]
    before = (step[b] + stroke.length[b] - 1) % stroke.length[b]
    w_before = stroke.wall_v[b, before, e] + wp.vec2d(ZERO, body.v[b])
    w_change = wp.dot(stroke.wall_v[b, row, e] - w_before, normal)
    wall.dpdn_a[b, e] = params.rho * (wp.dot(params.body_force, normal) - w_change / dt[b])
    wall.dpdn_b[b, e] = -params.rho / dt[b] * normal[1]


@wp.kernel(module=BODY_MODULE)
def wall_source(wall: Wall, u_star: wp.array2d(dtype=wp.vec2d), stroke: Stroke, body: Body,
                params: BodyParams, progress: Progress, rhs_a: wp.array2d(dtype=wp.float64),
                rhs_b: wp.array2d(dtype=wp.float64)):
    """The wall's share of eq. 9's right side [Pa/m^2], P = P_a + V P_b.

    Wall element e misses the volume flux (u_e - W_e).n_e ds_e [m^2/s] in the cut MPS
    divergence: u_e = sum_i psi_ie u*_i the water's velocity there, W_e = w_e + V e_y the wall's
    (w_e its deformation velocity, V the body's). Scattered to the stencil nodes by the adjoint
    of the interpolation, rho/dt psi_ie flux / A, it turns the cut divergence into a balance
    over the wet volume: the V-free part goes to rhs_a, the part per unit V, -n_y ds, to rhs_b.
    Under a body force f_w along a walled axis the flux is that of u* - dt f_w, the hydrostatic
    part being carried across the cut pairs (kernels.fluid.pressure_rhs)."""
    step = progress.step
    cell_area = params.cell_area
    rho = params.rho
    dt = progress.dt
    status = progress.status
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    ue = wp.vec2d(ZERO, ZERO)
    for s in range(wall.count[b, e]):
        ue += u_star[b, wall.index[b, e, s]] * wall.psi[b, e, s]
    normal = stroke.wall_n[b, row, e]
    ds = stroke.wall_ds[b, row, e]
    flux_a = wp.dot(ue - params.hydrostatic * dt[b] - stroke.wall_v[b, row, e], normal) * ds
    flux_b = -normal[1] * ds
    if params.wall_pressure == 2:   # neumann: the wall's dP/dn, for wall_pressure_force
        wall_dpdn(wall, stroke, body, params, step, dt, b, e, row)
    scale = rho / dt[b] / cell_area
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        wp.atomic_add(rhs_a, b, i, scale * wall.psi[b, e, s] * flux_a)
        wp.atomic_add(rhs_b, b, i, scale * wall.psi[b, e, s] * flux_b)


@wp.kernel(module=BODY_MODULE)
def wall_gradient(wall: Wall, p: wp.array2d(dtype=wp.float64), stroke: Stroke,
                  params: BodyParams, x: wp.array(dtype=wp.vec2d), progress: Progress,
                  u_new: wp.array2d(dtype=wp.vec2d)):
    """method.wall_gradient = closed: the wall's share of eq. 4 at the nodes of its stencils,
    u** -= dt/rho g_i with g_i = -sum_e psi_ie (P_e - P_i) n_e ds_e / A [Pa/m], P_e = sum_j
    psi_je P_j, taken of P - rho f_w.x under a body force f_w (so the hydrostatic pressure,
    whose cut pairs kernels.fluid.projection completes, pushes nothing here).

    It is the adjoint of wall_source's flux (the gradient -dt/rho D^T of the divergence eq. 9's
    right side is built from), in difference form so a constant pressure pushes nothing: the
    truncated support of a cut node closed by the wall's pressure. With it the projection
    I - dt/rho G L^-1 D has no eigenvalue above one beside the wall; with the cut gradient
    alone it has (1.03 beside a cylinder of 10 spacings, modes within 2 h of the contour)."""
    step = progress.step
    status = progress.status
    dt = progress.dt
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    accel = params.hydrostatic * params.rho
    pe = ZERO
    for s in range(wall.count[b, e]):
        j = wall.index[b, e, s]
        pe += wall.psi[b, e, s] * (p[b, j] - wp.dot(accel, x[j]))
    push = stroke.wall_n[b, row, e] * (stroke.wall_ds[b, row, e] * dt[b]
                                       / (params.rho * params.cell_area))
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        jump = pe - (p[b, i] - wp.dot(accel, x[i]))
        wp.atomic_add(u_new, b, i, push * (wall.psi[b, e, s] * jump))


@wp.func
def push_wall_pressure(wall: Wall, stroke: Stroke, body: Body, acc: wp.array2d(dtype=wp.float64),
                       b: int, e: int, row: int, pa: wp.float64, pb: wp.float64):
    """Element e's P_a and P_b [Pa] kept in the wall, and their y force -P_e n_y ds_e [N/m]
    summed over creature b's wall (unless its force is the water's reaction)."""
    wall.p_a[b, e] = pa
    wall.p_b[b, e] = pb
    if body.reaction[b] == 1:
        return
    lift = -stroke.wall_n[b, row, e][1] * stroke.wall_ds[b, row, e]
    wp.atomic_add(acc, b, ACC_FORCE_A, pa * lift)
    wp.atomic_add(acc, b, ACC_FORCE_B, pb * lift)


@wp.kernel(module=BODY_MODULE)
def wall_pressure_force(wall: Wall, p_a: wp.array2d(dtype=wp.float64),
                        p_b: wp.array2d(dtype=wp.float64), stroke: Stroke,
                        step: wp.array(dtype=wp.int32), body: Body, params: BodyParams,
                        status: wp.array(dtype=wp.int32), acc: wp.array2d(dtype=wp.float64)):
    """P_a and P_b carried to wall element e (P_e = sum_i psi_ie P_i), and the y force
    -P_e n_y ds_e [N/m] of each summed over creature b's wall (unless its force is the
    water's reaction, ``reaction_force``).

    With method.wall_interpolation = neumann (params.wall_pressure = 2) the Shepard average,
    which lies at the stencil's mean distance delta_e off the wall, is carried to the wall
    along the normal by the wall's Neumann condition (the momentum equation's normal part at a
    wall the water moves with, viscous and curvature terms left out): P_e - delta_e dP/dn,
    dP/dn = rho (f - dW/dt).n_e with dW/dt = (W_e - W_e^before)/dt the wall's acceleration
    over the step (its V-free part for P_a, its part per unit V, -rho/dt n_y, for P_b;
    wall_source stores both)."""
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    pa = ZERO
    pb = ZERO
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        pa += wall.psi_force[b, e, s] * p_a[b, i]
        pb += wall.psi_force[b, e, s] * p_b[b, i]
    if params.wall_pressure == 2:
        pa -= wall.offset[b, e] * wall.dpdn_a[b, e]
        pb -= wall.offset[b, e] * wall.dpdn_b[b, e]
    push_wall_pressure(wall, stroke, body, acc, b, e, row, pa, pb)


@wp.kernel(module=BODY_MODULE)
def reaction_force(grid: Grid, presence: Presence, p_a: wp.array2d(dtype=wp.float64),
                   p_b: wp.array2d(dtype=wp.float64), params: BodyParams, body: Body,
                   status: wp.array(dtype=wp.int32), acc: wp.array2d(dtype=wp.float64)):
    """The y pressure force on the body [N/m] as the water's reaction (Newton's third law):
    minus the momentum per unit time the projection (eqs. 4, 8) gives the water through the
    body's cut pairs. With a_i = sum_j kept (x_j - x_i) / |x_j - x_i|^2 w_ij, the projection
    gives the water sum_i -A <grad P>_i = -A d/n0 sum_i sum_j (P_j - P_i) (...) = 2 A d/n0
    sum_i P_i a_i (each kept pair counted from both ends, A the cell area); a_i is zero but
    for nodes whose stencil the body cuts, and sums to zero over them (a constant pressure
    pushes nothing). So F = -2 A d/n0 sum_i P_i a_i.y, summed over the water nodes within
    ``reach`` of the contour, for P_a (ACC_FORCE_A) and P_b (ACC_FORCE_B). Under a body force
    f_w along a walled axis the projection also gives each cut node -A C_i per unit time, C_i
    the cut pairs' hydrostatic share of eq. 4 (kernels.fluid.projection): A C_i.y joins F_a."""
    x = grid.x
    re = grid.re
    nbr = grid.nbr
    count = grid.count
    n0 = grid.n0
    cut = presence.cut
    active = presence.active
    distance = presence.distance
    reach = params.reach
    cell_area = params.cell_area
    b, i = wp.tid()
    if status[b] != RUNNING or body.reaction[b] == 0:
        return
    if active[b, i] == 0 or distance[b, i] > reach:
        return
    a = ZERO
    for k in range(count[i]):
        if cut[b, i, k] == wp.uint8(0):
            r = x[nbr[i, k]] - x[i]
            d2 = wp.dot(r, r)
            a += r[1] / d2 * weight(wp.sqrt(d2), re[i])
    f = -TWO * TWO * cell_area * a / n0[i]    # -2 A d / n0 a_y, d = 2
    hydro = params.hydrostatic
    if hydro[0] != ZERO or hydro[1] != ZERO:
        completion = cut_hydrostatic_gradient(grid, cut, b, i, hydro * params.rho)
        wp.atomic_add(acc, b, ACC_FORCE_A, cell_area * completion[1])
    wp.atomic_add(acc, b, ACC_FORCE_A, f * p_a[b, i])
    wp.atomic_add(acc, b, ACC_FORCE_B, f * p_b[b, i])


@wp.kernel(module=BODY_MODULE)
def wall_pressure_x(wall: Wall, stroke: Stroke, step: wp.array(dtype=wp.int32), body: Body,
                    status: wp.array(dtype=wp.int32), acc: wp.array2d(dtype=wp.float64)):
    """The x force of the wall pressure [N/m], -P_e n_x ds_e summed over creature b's wall, with
    P_e = P_a,e + V P_b,e at the velocity V the pressure is taken at (after the body's
    velocity is known; the y force is wall_pressure_force's)."""
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    pe = wall.p_a[b, e] + body.v_pressure[b] * wall.p_b[b, e]
    wp.atomic_add(acc, b, ACC_PRESSURE_X,
                  -pe * stroke.wall_n[b, row, e][0] * stroke.wall_ds[b, row, e])


@wp.kernel(module=BODY_MODULE)
def implicit_body_velocity(acc: wp.array2d(dtype=wp.float64), body: Body, params: BodyParams,
                           dt: wp.array(dtype=wp.float64), status: wp.array(dtype=wp.int32),
                           fault: wp.array(dtype=wp.int32),
                           fault_value: wp.array(dtype=wp.float64)):
    """The body's new velocity, implicit in the pressure (sec. 4): with the wall forces
    F = F_a + V F_b of P = P_a + V P_b, m (V - V_n) / dt = F gives
    V = (m V_n / dt + F_a) / (m / dt - F_b); the added mass m_a = -dt F_b [kg/m] must be
    positive. With ``viscous_pairs`` the viscous force of wall_viscous (explicit) joins F_a.
    The pressure is then taken at V, or, when the eqs. 10-12 force drives the body
    (explicitly), at V_n. force_wall is the pressure's part of m (V - V_n) / dt."""
    b = wp.tid()
    if status[b] != RUNNING:
        return
    m = body.mass[b]
    h = dt[b]
    f_a = acc[b, ACC_FORCE_A]
    if params.viscous_pairs >= 1:
        f_a = f_a + acc[b, ACC_VISCOUS_Y]
    f_b = acc[b, ACC_FORCE_B]
    added = -h * f_b
    if not added > ZERO:
        flag(fault, fault_value, b, FAULT_ADDED_MASS, added)
    v_old = body.v[b]
    v_new = (m * v_old / h + f_a) / (m / h - f_b)
    body.added_mass[b] = added
    body.v_implicit[b] = v_new
    body.force_wall[b] = m * (v_new - v_old) / h
    if params.viscous_pairs >= 1:
        body.force_wall[b] = body.force_wall[b] - acc[b, ACC_VISCOUS_Y]
    if body.paper_drive[b] == 1:
        body.v_pressure[b] = v_old
    else:
        body.v_pressure[b] = v_new


@wp.func
def weight_gradient(d: wp.vec2d, re: wp.float64) -> wp.vec2d:
    """Gradient of eq. 2 with respect to the point it is taken at, d = x_k - x_j [1/m]."""
    r = wp.length(d)
    s = TWO * r / re
    if r == ZERO or s >= TWO:
        return wp.vec2d(ZERO, ZERO)
    if s < ONE:
        dw = wp.float64(-8.0) * r / (re * re)
    else:
        dw = wp.float64(4.0) / re * (s - TWO)
    return d * (dw / r)


@wp.kernel(module=BODY_MODULE)
def paper_wall_force(wall: Wall, x: wp.array(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d),
                     p: wp.array2d(dtype=wp.float64), stroke: Stroke, body: Body,
                     params: BodyParams, progress: Progress, acc: wp.array2d(dtype=wp.float64)):
    """Force of the water on wall particle k [N/m], eqs. 10-12, with the wall stencil's nodes j,
    summed over creature b's wall (y components):

        f_press = -m_k sum_j (p_k + p_j) / (2 rho n0) grad_k w_kj
        f_vis   = -m_k sum_j Pi_kj / n0 grad_k w_kj,   Pi = -c mu + 2 mu^2 (mu < 0), else 0,
        mu = r_e v_kj.r_kj / (r_kj^2 + 0.01 r_e^2),    v_kj = v_k - u_j,  r_kj = x_k - x_j,

    SPH sums with particle volume h^2 and the kernel normalised on the lattice (w / (n0 h^2));
    rho-bar = rho (one density). The wall particle moves at its deformation velocity plus the
    body's velocity at which the pressure was taken; p_k = P_a,k + V P_b,k. The paper leaves
    the wall particle's mass open: m_k = rho n0 h^2 ds_k / (2 r_e) makes a uniform pressure on
    a flat wall push with p ds (the half-plane integral of grad w is 2 r_e in the continuum),
    and n0 then cancels. Two departures from the letter of eqs. 10-12: (p_k + p_j)/2 =
    p_k + (p_j - p_k)/2, and the p_k part's one-sided sum is replaced by its continuum value,
    -p_k n_k ds_k, so the force does not depend on the pressure's (arbitrary) level off the
    lattice's symmetry points; and Pi is Monaghan's -c mu + 2 mu^2 (the paper prints
    -(c mu + 2 mu^2), which would pull approaching bodies together)."""
    step = progress.step
    re = params.re_base
    h = params.h
    rho = params.rho
    status = progress.status
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        return
    ds = stroke.wall_ds[b, row, e]
    xe = stroke.wall_x[b, row, e] + place_of(body, b)
    ve = stroke.wall_v[b, row, e] + wp.vec2d(ZERO, body.v_pressure[b])
    pe = wall.p_a[b, e] + body.v_pressure[b] * wall.p_b[b, e]
    c = body.sound_speed[b]
    scale = h * h * ds / (TWO * re)
    fp = wp.vec2d(ZERO, ZERO)
    fv = wp.vec2d(ZERO, ZERO)
    for s in range(wall.count[b, e]):
        j = wall.index[b, e, s]
        rkj = xe - x[j]
        g = weight_gradient(rkj, re)
        fp -= g * (HALF * (p[b, j] - pe))
        mu = re * wp.dot(ve - u[b, j], rkj) / (wp.dot(rkj, rkj) + wp.float64(0.01) * re * re)
        if mu < ZERO:
            fv -= g * (rho * (-c * mu + TWO * mu * mu))
    f_press = fp * scale - stroke.wall_n[b, row, e] * (pe * ds)
    f_vis = fv * scale
    wp.atomic_add(acc, b, ACC_PAPER_PRESSURE, f_press[1])
    wp.atomic_add(acc, b, ACC_PAPER_VISCOUS, f_vis[1])


@wp.kernel(module=BODY_MODULE)
def move_body(acc: wp.array2d(dtype=wp.float64), body: Body, params: BodyParams,
              progress: Progress):
    """The body moves along y [m] at its new velocity [m/s]: the implicit one, or, driven by
    the eqs. 10-12 force F (explicitly), V_n + dt F / m. With ``params.reflecting``
    (method.projection = reflect) a free body then keeps 2 V - V_n at odd steps, its share of
    the water's reflection (kernels.fluid.advect_in_box)."""
    b = wp.tid()
    if progress.status[b] != RUNNING:
        return
    h = progress.dt[b]
    v_new = body.v_implicit[b]
    if body.paper_drive[b] == 1:
        force = acc[b, ACC_PAPER_PRESSURE] + acc[b, ACC_PAPER_VISCOUS]
        v_new = body.v[b] + h * force / body.mass[b]
    body.y[b] = body.y[b] + h * v_new
    if reflects_at(params.reflecting, progress.step[b]):
        body.v[b] = v_new + (v_new - body.v[b])
    else:
        body.v[b] = v_new
