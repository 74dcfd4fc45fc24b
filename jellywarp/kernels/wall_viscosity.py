"""Warp kernels of the no-slip wall's viscous stress between a body and the water: eq. 5's
pairs the body cuts, at the wall's velocity (method.wall_viscosity). Conventions:
kernels/bell.py."""

import warp as wp

from .bell import Body, BodyParams, Stroke, place_of, stroke_row
from .layout import ACC_VISCOUS_X, ACC_VISCOUS_Y, BODY_MODULE, DIM, HALF, ONE, RUNNING, TWO, ZERO
from .operators import weight
from .structs import Grid, Presence, Progress

EDGE = wp.constant(wp.float64(1.0 + 1.0e-9))   # an element's half length, widened by round-off


@wp.func
def wall_velocity_near(stroke: Stroke, body: Body, b: int, row: int, p: wp.vec2d) -> wp.vec2d:
    """The wall's velocity [m/s] at its element nearest to p [m]: the element's deformation
    velocity (as the wall samples carry it) plus the body's V e_y."""
    place = place_of(body, b)
    best = wp.float64(1.0e30)
    v = wp.vec2d(ZERO, ZERO)
    for e in range(stroke.wall_count[b, row]):
        d = wp.length(stroke.wall_x[b, row, e] + place - p)
        if d < best:
            best = d
            v = stroke.wall_v[b, row, e]
    return v + wp.vec2d(ZERO, body.v[b])


@wp.func
def wall_crossing(stroke: Stroke, body: Body, b: int, row: int, p: wp.vec2d,
                  q: wp.vec2d) -> wp.vec3d:
    """Where the ray from p [m] through q first meets the wall: (s, W), s the fraction of
    |q - p| at which it does (s > 0, beyond q for a node in the inactive band), W the velocity
    [m/s] of the wall element it meets (its deformation's plus V e_y). A ray that meets no
    element (one grazing the band) gives s = 1 and the element nearest the pair's midpoint."""
    place = place_of(body, b)
    d = q - p
    best = wp.float64(1.0e30)
    v = wp.vec2d(ZERO, ZERO)
    for e in range(stroke.wall_count[b, row]):
        n = stroke.wall_n[b, row, e]
        half = stroke.wall_ds[b, row, e] * HALF
        tangent = wp.vec2d(-n[1], n[0])
        across = d[0] * tangent[1] - d[1] * tangent[0]
        if across != ZERO:
            c = stroke.wall_x[b, row, e] + place - p
            s = (c[0] * tangent[1] - c[1] * tangent[0]) / across
            t = (c[0] * d[1] - c[1] * d[0]) / across
            if s > ZERO and s < best and wp.abs(t) <= half * EDGE:   # shared ends too
                best = s
                v = stroke.wall_v[b, row, e]
    if best == wp.float64(1.0e30):
        w = wall_velocity_near(stroke, body, b, row, (p + q) * HALF)
        return wp.vec3d(ONE, w[0], w[1])
    return wp.vec3d(best, v[0], v[1] + body.v[b])


@wp.kernel(module=BODY_MODULE)
def wall_viscous(grid: Grid, presence: Presence, u: wp.array2d(dtype=wp.vec2d), body: Body,
                 stroke: Stroke, params: BodyParams, progress: Progress,
                 u_star: wp.array2d(dtype=wp.vec2d), acc: wp.array2d(dtype=wp.float64)):
    """The viscous term of eq. 5 between the water and the body [N/m]: water node i's pairs the
    body cuts (to the nodes under it or in its inactive band, and across a membrane to the water
    beyond), counted from their water end(s). Times rho A (A the cell area) it is the momentum
    per unit time the wall's viscous stress gives the water; the body gets the opposite
    (ACC_VISCOUS_X, _Y), so water and body conserve it. ``viscous_pairs``:

    - 0 or 1: each pair takes the wall's velocity W at its element nearest the pair's midpoint
      (wall_velocity_near), nu 2d/(lambda_i n0_i) sum_j (W - u_i) w_ij, as if the wall were at
      node j. With 1 the water's u* gets it too (eq. 5 with these pairs kept, as the box's
      no-slip walls keep their mirror ghosts); with 0 it is only measured (the wall's no-slip
      reaches the water through the remap's wall samples alone).
    - 2: the wall at its own distance: node j's value is extrapolated along the pair through W
      where the pair meets the wall (wall_crossing, at s |x_j - x_i|), u_i + (W - u_i) / s, a
      ghost exact for velocities linear near the wall (Morris, Fox & Zhu 1997; W at node j,
      as with 1, is off by the gradient times (1 - s) |x_j - x_i|). As 1/s grows with a node
      near the wall, the pairs are taken implicitly in u_i: u*_i += nu dt c S / (1 + nu dt c
      sum_j w_ij / s_j), c = 2d/(lambda_i n0_i), S = sum_j (W_j - u_i) w_ij / s_j; the body
      gets minus the same momentum."""
    x = grid.x
    re = grid.re
    nbr = grid.nbr
    count = grid.count
    cut = presence.cut
    active = presence.active
    status = progress.status
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if active[b, i] == 0 or presence.distance[b, i] > params.reach:
        return
    n = active.shape[1]
    row = stroke_row(stroke, progress.step, b, 0)
    s = wp.vec2d(ZERO, ZERO)
    stiffness = ZERO
    for k in range(count[i]):
        if cut[b, i, k] == wp.uint8(1):
            j = nbr[i, k]
            if j < n:
                w = weight(wp.length(x[j] - x[i]), re[i])
                if params.viscous_pairs == 2:
                    crossing = wall_crossing(stroke, body, b, row, x[i], x[j])
                    w = w / crossing[0]
                    wall_v = wp.vec2d(crossing[1], crossing[2])
                    stiffness += w
                else:
                    wall_v = wall_velocity_near(stroke, body, b, row, (x[i] + x[j]) * HALF)
                s += (wall_v - u[b, i]) * w
    c = TWO * DIM / (grid.lam[i] * grid.n0[i])
    lap = s * c
    if params.viscous_pairs == 2:
        dt = progress.dt[b]
        du = lap * (params.nu * dt / (ONE + params.nu * dt * c * stiffness))
        u_star[b, i] = u_star[b, i] + du
        f = du * (-params.rho * params.cell_area / dt)
    else:
        if params.viscous_pairs == 1:
            u_star[b, i] = u_star[b, i] + lap * (params.nu * progress.dt[b])
        f = lap * (-params.nu * params.rho * params.cell_area)
    wp.atomic_add(acc, b, ACC_VISCOUS_X, f[0])
    wp.atomic_add(acc, b, ACC_VISCOUS_Y, f[1])
