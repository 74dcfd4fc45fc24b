"""Warp kernels of the bodies of a batch against the node grid (paper sec. 4 and 6; DESIGN.md,
step 8): where each creature's body is, which nodes and pairs it takes out of the water, the
wall flux and pressure of the implicit coupling, the eqs. 10-12 force, the body's move, the
reflection of particles off it, its wall samples for the remap, and its record.

A contour is a closed polygon of M vertices (float64 ``vec2d``, counter-clockwise), edge k
running from vertex k to vertex (k + 1) mod M. Creature b's contour at its step k is row
``k mod length[b]`` of its stroke table (computed once per run, jellywarp.stroke) in the body
frame, placed at ``origin[b] + (0, y[b])`` in the grid. Wall elements are the pieces of at most
h/2 of the contour's edges (at most Mw per creature; unused slots past ``wall_count``).
Kernels are launched over (B, N), (B, Mw) or B and return at once for a creature that is not
running. They allocate nothing and import nothing of jellywarp.
"""

import warp as wp

from .fluid import (ACC_FORCE_A, ACC_FORCE_B, ACC_INSIDE, ACC_KINETIC, ACC_PAPER_PRESSURE,
                    ACC_PAPER_VISCOUS, ACC_REFLECTED, FAULT_ADDED_MASS, FAULT_INSIDE,
                    FAULT_STENCIL, FAULT_VELOCITY, NUM_FLUID_FIELDS, RUNNING, flag, weight)
from .geometry import contour_distance, crosses_contour, distance_to_segment, winding_number

ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))
HALF = wp.constant(wp.float64(0.5))
TWO = wp.constant(wp.float64(2.0))
HIDDEN = wp.constant(wp.float64(1.0e9))   # where samples that carry no water are sent [m]

# history columns of a body, after the fluid's
H_BODY_Y = wp.constant(NUM_FLUID_FIELDS + 0)        # place in the world [m]
H_BODY_V = wp.constant(NUM_FLUID_FIELDS + 1)        # velocity [m/s]
H_ADDED_MASS = wp.constant(NUM_FLUID_FIELDS + 2)    # [kg/m]
H_BENDING = wp.constant(NUM_FLUID_FIELDS + 3)       # bending energy (sec. 5)
H_FORCE_WALL = wp.constant(NUM_FLUID_FIELDS + 4)    # wall pressure force that drove it [N/m]
H_PAPER_PRESSURE = wp.constant(NUM_FLUID_FIELDS + 5)   # eqs. 10-12 [N/m]
H_PAPER_VISCOUS = wp.constant(NUM_FLUID_FIELDS + 6)
H_INSIDE = wp.constant(NUM_FLUID_FIELDS + 7)
H_REFLECTED = wp.constant(NUM_FLUID_FIELDS + 8)
NUM_BODY_FIELDS = 9


@wp.struct
class Stroke:
    """Each creature's prescribed stroke, one row per step of its table (body frame)."""

    contour: wp.array3d(dtype=wp.vec2d)      # (B, L, M) vertices [m]
    edge_velocity: wp.array3d(dtype=wp.vec2d)   # (B, L, M) normal velocity of each edge [m/s]
    wall_x: wp.array3d(dtype=wp.vec2d)       # (B, L, Mw) wall element midpoints [m]
    wall_n: wp.array3d(dtype=wp.vec2d)       # (B, L, Mw) their outward unit normals
    wall_ds: wp.array3d(dtype=wp.float64)    # (B, L, Mw) their lengths [m]
    wall_v: wp.array3d(dtype=wp.vec2d)       # (B, L, Mw) their normal deformation velocity [m/s]
    wall_count: wp.array2d(dtype=wp.int32)   # (B, L) wall elements in use
    bending: wp.array2d(dtype=wp.float64)    # (B, L) bending energy h^T A^-1 h at that step
    box_lo: wp.array2d(dtype=wp.vec2d)       # (B, L) the contour's bounding box [m]
    box_hi: wp.array2d(dtype=wp.vec2d)
    length: wp.array(dtype=wp.int32)         # (B,) rows of the table: the step is taken mod it


@wp.struct
class Body:
    """Each creature's body: where it is and how it moves (one entry per creature)."""

    origin: wp.array(dtype=wp.vec2d)         # body frame origin in the grid at y = 0 [m]
    y: wp.array(dtype=wp.float64)            # its place along y in the grid [m]
    v: wp.array(dtype=wp.float64)            # its velocity [m/s]
    shift: wp.array(dtype=wp.float64)        # how far the grid has followed it [m]
    mass: wp.array(dtype=wp.float64)         # area times rho [kg/m]
    follow: wp.array(dtype=wp.int32)         # 1: the grid follows it by whole rows
    paper_drive: wp.array(dtype=wp.int32)    # 1: driven by the eqs. 10-12 force, explicitly
    reaction: wp.array(dtype=wp.int32)       # 1: its pressure force is the water's reaction
    sound_speed: wp.array(dtype=wp.float64)  # c of eq. 12 [m/s]
    v_implicit: wp.array(dtype=wp.float64)   # this step: the implicit velocity [m/s]
    v_pressure: wp.array(dtype=wp.float64)   # this step: the velocity the pressure is taken at
    added_mass: wp.array(dtype=wp.float64)   # this step [kg/m]
    force_wall: wp.array(dtype=wp.float64)   # this step: m (V_implicit - V) / dt [N/m]


@wp.struct
class Wall:
    """This step's wall elements against the nodes: interpolation stencils and pressures."""

    index: wp.array3d(dtype=wp.int32)        # (B, Mw, S) stencil nodes
    psi: wp.array3d(dtype=wp.float64)        # (B, Mw, S) their weights, summing to one
    psi_force: wp.array3d(dtype=wp.float64)  # (B, Mw, S) the weights that carry the pressure
    count: wp.array2d(dtype=wp.int32)        # (B, Mw) stencil sizes (0 for unused elements)
    p_a: wp.array2d(dtype=wp.float64)        # (B, Mw) P_a at the element [Pa]
    p_b: wp.array2d(dtype=wp.float64)        # (B, Mw) P_b at the element [Pa s/m]


@wp.func
def stroke_row(stroke: Stroke, step: wp.array(dtype=wp.int32), b: int, ahead: int) -> int:
    """Row of creature b's stroke table for its step + ``ahead``."""
    return (step[b] + ahead) % stroke.length[b]


@wp.func
def place_of(body: Body, b: int) -> wp.vec2d:
    """Body frame -> grid: the offset of creature b's body [m]."""
    return body.origin[b] + wp.vec2d(ZERO, body.y[b])


# --------------------------------------------------------------------------------------------
# Placement: the contour, the nodes and pairs it takes, the wall stencils
# --------------------------------------------------------------------------------------------
@wp.kernel
def place_contour(stroke: Stroke, step: wp.array(dtype=wp.int32), ahead: int, body: Body,
                  status: wp.array(dtype=wp.int32), contour: wp.array2d(dtype=wp.vec2d),
                  box: wp.array2d(dtype=wp.vec2d)):
    """Creature b's contour [m] at its step + ``ahead`` (0: now, 1: after this step), in the
    grid at its body's present place, and its bounding box (lower and upper corner)."""
    b, m = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, ahead)
    offset = place_of(body, b)
    contour[b, m] = stroke.contour[b, row, m] + offset
    if m == 0:
        box[b, 0] = stroke.box_lo[b, row] + offset
        box[b, 1] = stroke.box_hi[b, row] + offset


@wp.func
def box_distance(p: wp.vec2d, box: wp.array2d(dtype=wp.vec2d), b: int) -> wp.float64:
    """Distance [m] from p to creature b's contour's bounding box (0 inside it): a lower bound
    of the distance to the contour."""
    lo = box[b, 0]
    hi = box[b, 1]
    dx = wp.max(wp.max(lo[0] - p[0], p[0] - hi[0]), ZERO)
    dy = wp.max(wp.max(lo[1] - p[1], p[1] - hi[1]), ZERO)
    return wp.sqrt(dx * dx + dy * dy)


@wp.func
def classify(p: wp.vec2d, contour: wp.array(dtype=wp.vec2d), box: wp.array2d(dtype=wp.vec2d),
             margin: wp.float64, cutoff: wp.float64, distance: wp.array2d(dtype=wp.float64),
             active: wp.array2d(dtype=wp.int32), b: int, i: int):
    """Node at p is water (active 1) unless inside the contour or within ``margin`` of it.
    Its distance to the contour is exact within ``cutoff`` of the contour's bounding box;
    farther, the distance to the box stands for it (a lower bound, beyond every threshold the
    step compares it with)."""
    far = box_distance(p, box, b)
    if far > cutoff:
        distance[b, i] = far
        active[b, i] = 1
        return
    d = contour_distance(p, contour)
    distance[b, i] = d
    if winding_number(p, contour) != 0 or d < margin:
        active[b, i] = 0
    else:
        active[b, i] = 1


@wp.kernel
def classify_nodes(x: wp.array(dtype=wp.vec2d), contour: wp.array2d(dtype=wp.vec2d),
                   box: wp.array2d(dtype=wp.vec2d), margin: wp.float64, cutoff: wp.float64,
                   status: wp.array(dtype=wp.int32), active: wp.array2d(dtype=wp.int32),
                   distance: wp.array2d(dtype=wp.float64)):
    """Node i is water for creature b (active = 1) unless it lies inside b's contour (winding
    number != 0) or within ``margin`` [m] of it (MPS operators are singular for close pairs);
    ``distance`` is its distance to the contour [m] (exact within ``cutoff`` of the contour's
    bounding box, a lower bound beyond)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    classify(x[i], contour[b], box, margin, cutoff, distance, active, b, i)


@wp.kernel
def cut_pairs(x: wp.array(dtype=wp.vec2d), nbr: wp.array2d(dtype=wp.int32),
              count: wp.array(dtype=wp.int32), contour: wp.array2d(dtype=wp.vec2d),
              reach: wp.float64, distance: wp.array2d(dtype=wp.float64),
              active: wp.array2d(dtype=wp.int32), status: wp.array(dtype=wp.int32),
              cut: wp.array3d(dtype=wp.uint8)):
    """Creature b's cut of node i's neighbour pairs: pair k is cut (1) when node i or its
    neighbour j is under the body, or the segment x_i x_j crosses the contour, so that no
    operator pair reaches through the bell. A ghost counts as water. Nodes farther than
    ``reach`` [m] (at least the largest r_e plus the inactive margin) from the contour can have
    no such pair and keep all."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    n = active.shape[1]
    if active[b, i] == 0:
        for k in range(count[i]):
            cut[b, i, k] = wp.uint8(1)
        return
    if distance[b, i] > reach:
        for k in range(count[i]):
            cut[b, i, k] = wp.uint8(0)
        return
    body = contour[b]
    for k in range(count[i]):
        j = nbr[i, k]
        water = True
        if j < n:
            water = active[b, j] == 1
        if water and not crosses_contour(x[i], x[j], body):
            cut[b, i, k] = wp.uint8(0)
        else:
            cut[b, i, k] = wp.uint8(1)


@wp.kernel
def wall_stencil(grid: wp.uint64, grid_points: wp.array(dtype=wp.vec3),
                 x: wp.array(dtype=wp.vec2d), active: wp.array2d(dtype=wp.int32),
                 contour: wp.array2d(dtype=wp.vec2d), stroke: Stroke,
                 step: wp.array(dtype=wp.int32), body: Body, radius: wp.float64,
                 linear: int, status: wp.array(dtype=wp.int32), wall: Wall,
                 fault: wp.array(dtype=wp.int32), fault_value: wp.array(dtype=wp.float64)):
    """Interpolation stencil of creature b's wall element e (on the contour, outward normal
    n_e): the water nodes i within ``radius`` [m] that see it from the water side (the segment
    from x_i to x_e + 1e-6 radius n_e crosses no edge), weighted by eq. 2 and normalised to sum
    to one (Shepard); with ``linear`` = 1, the pressure's made linearly exact
    (``linear_weights``). An element that sees no water node is a fault (the body is too close
    to a wall or thinner than the node spacing).

    By default the same weights psi_ie carry node pressures to the wall (P_e = sum_i psi_ie P_i)
    and wall fluxes to the nodes (their adjoint), so the pressure's work on the bell and the
    volume the bell displaces are one and the same sum (see wall_source and
    wall_pressure_force); the linear pressure weights give that up.
    """
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 0)
    if e >= stroke.wall_count[b, row]:
        wall.count[b, e] = 0
        return
    xe = stroke.wall_x[b, row, e] + place_of(body, b)
    seen = xe + stroke.wall_n[b, row, e] * (radius * wp.float64(1.0e-6))
    n_real = active.shape[1]
    width = wall.index.shape[2]
    shape = contour[b]
    n = int(0)
    total = ZERO
    q = wp.hash_grid_query(grid, wp.vec3(wp.float32(xe[0]), wp.float32(xe[1]), 0.0),
                           wp.float32(radius) * 1.001)
    i = int(0)
    while wp.hash_grid_query_next(q, i):
        if i < n_real and n < width:
            if active[b, i] == 1:
                d = wp.length(x[i] - xe)
                if d < radius:
                    if not crosses_contour(x[i], seen, shape):
                        w = weight(d, radius)
                        wall.index[b, e, n] = wp.int32(i)
                        wall.psi[b, e, n] = w
                        total += w
                        n += 1
    for s in range(n):
        wall.psi[b, e, s] = wall.psi[b, e, s] / total
        wall.psi_force[b, e, s] = wall.psi[b, e, s]
    wall.count[b, e] = n
    if n == 0:
        flag(fault, fault_value, b, FAULT_STENCIL, wp.float64(e))
    if linear == 1 and n >= 3:
        linear_weights(x, xe, radius, wall, b, e, n)


@wp.func
def linear_weights(x: wp.array(dtype=wp.vec2d), xe: wp.vec2d, radius: wp.float64, wall: Wall,
                   b: int, e: int, n: int):
    """Wall element e's Shepard weights w_i (summing to one) made linear moving least squares
    ones for the pressure that pushes the body (``psi_force``): psi_i = w_i [1 0 0] M^-1 p_i,
    M = sum_i w_i p_i p_i^T, p_i = [1, dx_i, dy_i] / radius, dx = x_i - x_e. Then
    sum_i psi_i f_i is exact for linear f: the pressure is extrapolated to the wall instead of
    averaged at the stencil's centroid, some 0.8 h into the water (an O(h) bias). A stencil
    too flat for M (|det M| < 1e-9) keeps its Shepard weights."""
    m = wp.mat33d()
    for s in range(n):
        d = (x[wall.index[b, e, s]] - xe) / radius
        p = wp.vec3d(ONE, d[0], d[1])
        m += wp.outer(p, p) * wall.psi[b, e, s]
    if wp.abs(wp.determinant(m)) < wp.float64(1.0e-9):
        return
    row = wp.inverse(m)
    c = wp.vec3d(row[0, 0], row[0, 1], row[0, 2])
    for s in range(n):
        d = (x[wall.index[b, e, s]] - xe) / radius
        wall.psi_force[b, e, s] = wall.psi[b, e, s] * wp.dot(c, wp.vec3d(ONE, d[0], d[1]))


# --------------------------------------------------------------------------------------------
# The implicit coupling: wall flux, wall pressure, the body's velocity
# --------------------------------------------------------------------------------------------
@wp.kernel
def wall_source(wall: Wall, u_star: wp.array2d(dtype=wp.vec2d), stroke: Stroke,
                step: wp.array(dtype=wp.int32), cell_area: wp.float64, rho: wp.float64,
                dt: wp.array(dtype=wp.float64), status: wp.array(dtype=wp.int32),
                rhs_a: wp.array2d(dtype=wp.float64), rhs_b: wp.array2d(dtype=wp.float64)):
    """The wall's share of eq. 9's right side [Pa/m^2], P = P_a + V P_b.

    Wall element e misses the volume flux (u_e - W_e).n_e ds_e [m^2/s] in the cut MPS
    divergence: u_e = sum_i psi_ie u*_i the water's velocity there, W_e = w_e + V e_y the wall's
    (w_e its deformation velocity, V the body's). Scattered to the stencil nodes by the adjoint
    of the interpolation, rho/dt psi_ie flux / A, it turns the cut divergence into a balance
    over the wet volume: the V-free part goes to rhs_a, the part per unit V, -n_y ds, to rhs_b."""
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
    flux_a = wp.dot(ue - stroke.wall_v[b, row, e], normal) * ds
    flux_b = -normal[1] * ds
    scale = rho / dt[b] / cell_area
    for s in range(wall.count[b, e]):
        i = wall.index[b, e, s]
        wp.atomic_add(rhs_a, b, i, scale * wall.psi[b, e, s] * flux_a)
        wp.atomic_add(rhs_b, b, i, scale * wall.psi[b, e, s] * flux_b)


@wp.kernel
def wall_pressure_force(wall: Wall, p_a: wp.array2d(dtype=wp.float64),
                        p_b: wp.array2d(dtype=wp.float64), stroke: Stroke,
                        step: wp.array(dtype=wp.int32), body: Body,
                        status: wp.array(dtype=wp.int32), acc: wp.array2d(dtype=wp.float64)):
    """P_a and P_b carried to wall element e (P_e = sum_i psi_ie P_i), and the y force
    -P_e n_y ds_e [N/m] of each summed over creature b's wall (unless its force is the
    water's reaction, ``reaction_force``)."""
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
    wall.p_a[b, e] = pa
    wall.p_b[b, e] = pb
    if body.reaction[b] == 1:
        return
    lift = -stroke.wall_n[b, row, e][1] * stroke.wall_ds[b, row, e]
    wp.atomic_add(acc, b, ACC_FORCE_A, pa * lift)
    wp.atomic_add(acc, b, ACC_FORCE_B, pb * lift)


@wp.kernel
def reaction_force(x: wp.array(dtype=wp.vec2d), re: wp.array(dtype=wp.float64),
                   nbr: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                   cut: wp.array3d(dtype=wp.uint8), n0: wp.array(dtype=wp.float64),
                   p_a: wp.array2d(dtype=wp.float64), p_b: wp.array2d(dtype=wp.float64),
                   active: wp.array2d(dtype=wp.int32), distance: wp.array2d(dtype=wp.float64),
                   reach: wp.float64, cell_area: wp.float64, body: Body,
                   status: wp.array(dtype=wp.int32), acc: wp.array2d(dtype=wp.float64)):
    """The y pressure force on the body [N/m] as the water's reaction (Newton's third law):
    minus the momentum per unit time the projection (eqs. 4, 8) gives the water through the
    body's cut pairs. With a_i = sum_j kept (x_j - x_i) / |x_j - x_i|^2 w_ij, the projection
    gives the water sum_i -A <grad P>_i = -A d/n0 sum_i sum_j (P_j - P_i) (...) = 2 A d/n0
    sum_i P_i a_i (each kept pair counted from both ends, A the cell area); a_i is zero but
    for nodes whose stencil the body cuts, and sums to zero over them (a constant pressure
    pushes nothing). So F = -2 A d/n0 sum_i P_i a_i.y, summed over the water nodes within
    ``reach`` of the contour, for P_a (ACC_FORCE_A) and P_b (ACC_FORCE_B)."""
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
    wp.atomic_add(acc, b, ACC_FORCE_A, f * p_a[b, i])
    wp.atomic_add(acc, b, ACC_FORCE_B, f * p_b[b, i])


@wp.kernel
def implicit_body_velocity(acc: wp.array2d(dtype=wp.float64), body: Body,
                           dt: wp.array(dtype=wp.float64), status: wp.array(dtype=wp.int32),
                           fault: wp.array(dtype=wp.int32),
                           fault_value: wp.array(dtype=wp.float64)):
    """The body's new velocity, implicit in the pressure (sec. 4): with the wall forces
    F = F_a + V F_b of P = P_a + V P_b, m (V - V_n) / dt = F gives
    V = (m V_n / dt + F_a) / (m / dt - F_b); the added mass m_a = -dt F_b [kg/m] must be
    positive. The pressure is then taken at V, or, when the eqs. 10-12 force drives the body
    (explicitly), at V_n."""
    b = wp.tid()
    if status[b] != RUNNING:
        return
    m = body.mass[b]
    h = dt[b]
    f_a = acc[b, ACC_FORCE_A]
    f_b = acc[b, ACC_FORCE_B]
    added = -h * f_b
    if not added > ZERO:
        flag(fault, fault_value, b, FAULT_ADDED_MASS, added)
    v_old = body.v[b]
    v_new = (m * v_old / h + f_a) / (m / h - f_b)
    body.added_mass[b] = added
    body.v_implicit[b] = v_new
    body.force_wall[b] = m * (v_new - v_old) / h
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


@wp.kernel
def paper_wall_force(wall: Wall, x: wp.array(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d),
                     p: wp.array2d(dtype=wp.float64), stroke: Stroke,
                     step: wp.array(dtype=wp.int32), body: Body, re: wp.float64, h: wp.float64,
                     rho: wp.float64, status: wp.array(dtype=wp.int32),
                     acc: wp.array2d(dtype=wp.float64)):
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


@wp.kernel
def move_body(acc: wp.array2d(dtype=wp.float64), body: Body, dt: wp.array(dtype=wp.float64),
              status: wp.array(dtype=wp.int32)):
    """The body moves along y [m] at its new velocity [m/s]: the implicit one, or, driven by
    the eqs. 10-12 force F (explicitly), V_n + dt F / m."""
    b = wp.tid()
    if status[b] != RUNNING:
        return
    v_new = body.v_implicit[b]
    if body.paper_drive[b] == 1:
        force = acc[b, ACC_PAPER_PRESSURE] + acc[b, ACC_PAPER_VISCOUS]
        v_new = body.v[b] + dt[b] * force / body.mass[b]
    body.y[b] = body.y[b] + dt[b] * v_new
    body.v[b] = v_new


# --------------------------------------------------------------------------------------------
# The particles and the moved body: hiding, reflection, wall samples, the inside check
# --------------------------------------------------------------------------------------------
@wp.kernel
def hide_inactive(active: wp.array2d(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                  x: wp.array2d(dtype=wp.vec2d)):
    """Nodes under the body carry no water: their moved particle is sent far from every node."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if active[b, i] == 0:
        x[b, i] = wp.vec2d(HIDDEN, HIDDEN)


@wp.kernel
def reflect_off_contour(x: wp.array2d(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d),
                        contour: wp.array2d(dtype=wp.vec2d), box: wp.array2d(dtype=wp.vec2d),
                        stroke: Stroke,
                        step: wp.array(dtype=wp.int32), body: Body,
                        status: wp.array(dtype=wp.int32), acc: wp.array2d(dtype=wp.float64)):
    """Elastic collision with the moved body (sec. 4): a moved particle that ended inside
    creature b's contour is mirrored across the nearest edge k, and its velocity relative to
    that edge (moving at its normal deformation velocity plus the body's) has its normal
    component reversed. A mirror image that is still inside (a concave corner) is put just
    outside the nearest point instead. acc[b, ACC_REFLECTED] counts the particles reflected."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    shape = contour[b]
    p = x[b, i]
    if box_distance(p, box, b) > ZERO:
        return
    if winding_number(p, shape) == 0:
        return
    wp.atomic_add(acc, b, ACC_REFLECTED, ONE)
    m = shape.shape[0]
    best = wp.float64(1.0e300)
    c = p
    n = wp.vec2d(ZERO, ZERO)
    nearest = int(0)
    for k in range(m):
        a = shape[k]
        e = shape[(k + 1) % m]
        d = distance_to_segment(p, a, e)
        if d < best:
            best = d
            ae = e - a
            t = wp.clamp(wp.dot(p - a, ae) / wp.dot(ae, ae), ZERO, ONE)
            c = a + ae * t
            n = wp.normalize(wp.vec2d(ae[1], -ae[0]))
            nearest = k
    q = p + n * (TWO * wp.dot(c - p, n))
    if winding_number(q, shape) != 0:
        q = c + n * wp.float64(1.0e-9)
    edge_v = stroke.edge_velocity[b, stroke_row(stroke, step, b, 1), nearest]
    v = u[b, i] - (edge_v + wp.vec2d(ZERO, body.v[b]))
    u[b, i] = u[b, i] - n * (TWO * wp.min(wp.dot(v, n), ZERO))
    x[b, i] = q


@wp.kernel
def wall_samples(stroke: Stroke, step: wp.array(dtype=wp.int32), body: Body, first: int,
                 nudge: wp.float64, slip: int, status: wp.array(dtype=wp.int32),
                 x: wp.array2d(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d)):
    """The moved body's wall elements as samples of the wall's velocity for the remap
    (no-slip): slot first + e holds element e of the next stroke row at the body's new place,
    with its normal deformation velocity plus the body's [m/s]; unused slots are hidden.

    A sample sits ``nudge`` [m] (a millionth of a spacing) off its edge into the water: exactly
    on the edge, whether the remap's crossing test hides it from the nodes beside it would be
    decided by the last bit of its position (it was, before: about half of them were hidden
    at random, and 1e-17 m changed the remapped velocity by 2e-3 m/s beside the bell).
    With ``slip`` = 1 every slot is hidden: the wall holds no tangential velocity (free slip;
    its normal velocity is the pressure's wall flux)."""
    b, e = wp.tid()
    if status[b] != RUNNING:
        return
    row = stroke_row(stroke, step, b, 1)
    if slip == 0 and e < stroke.wall_count[b, row]:
        x[b, first + e] = (stroke.wall_x[b, row, e] + place_of(body, b)
                           + stroke.wall_n[b, row, e] * nudge)
        u[b, first + e] = stroke.wall_v[b, row, e] + wp.vec2d(ZERO, body.v[b])
    else:
        x[b, first + e] = wp.vec2d(HIDDEN, HIDDEN)
        u[b, first + e] = wp.vec2d(ZERO, ZERO)


@wp.kernel
def set_inactive_velocity(active: wp.array2d(dtype=wp.int32), body: Body,
                          status: wp.array(dtype=wp.int32), u: wp.array2d(dtype=wp.vec2d)):
    """Nodes under the body move with it [m/s]."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if active[b, i] == 0:
        u[b, i] = wp.vec2d(ZERO, body.v[b])


@wp.kernel
def count_inside(x: wp.array2d(dtype=wp.vec2d), contour: wp.array2d(dtype=wp.vec2d),
                 box: wp.array2d(dtype=wp.vec2d), status: wp.array(dtype=wp.int32),
                 acc: wp.array2d(dtype=wp.float64)):
    """acc[b, ACC_INSIDE] counts creature b's moved particles that ended the step inside its
    body (after the reflection there must be none)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    p = x[b, i]
    if box_distance(p, box, b) == ZERO:
        if winding_number(p, contour[b]) != 0:
            wp.atomic_add(acc, b, ACC_INSIDE, ONE)


# --------------------------------------------------------------------------------------------
# The body's record and the grid following it
# --------------------------------------------------------------------------------------------
@wp.kernel
def record_body(acc: wp.array2d(dtype=wp.float64), stroke: Stroke,
                step: wp.array(dtype=wp.int32), body: Body, h: wp.float64,
                status: wp.array(dtype=wp.int32), fault: wp.array(dtype=wp.int32),
                fault_value: wp.array(dtype=wp.float64), sums: wp.array2d(dtype=wp.float64),
                rows: wp.array(dtype=wp.int32), history: wp.array3d(dtype=wp.float64)):
    """The body's part of creature b's step record (history columns H_BODY_Y on: its place in
    the world [m], velocity [m/s], added mass [kg/m], bending energy at the step's end, the
    implicit wall force and the eqs. 10-12 forces [N/m], particles inside and reflected); the
    checks (no particle inside, a finite velocity); the sums of eq. 13's time means (bending
    energy, the water's kinetic energy); and, when the grid follows the body, the whole rows
    it has moved (toward zero), taken off its place in the grid. A step that failed a check
    (here or before) adds nothing to the sums."""
    b = wp.tid()
    if status[b] != RUNNING:
        return
    row = step[b] % history.shape[1]
    bending = stroke.bending[b, stroke_row(stroke, step, b, 1)]
    history[b, row, H_BODY_Y] = body.y[b] + body.shift[b]
    history[b, row, H_BODY_V] = body.v[b]
    history[b, row, H_ADDED_MASS] = body.added_mass[b]
    history[b, row, H_BENDING] = bending
    history[b, row, H_FORCE_WALL] = body.force_wall[b]
    history[b, row, H_PAPER_PRESSURE] = acc[b, ACC_PAPER_PRESSURE]
    history[b, row, H_PAPER_VISCOUS] = acc[b, ACC_PAPER_VISCOUS]
    history[b, row, H_INSIDE] = acc[b, ACC_INSIDE]
    history[b, row, H_REFLECTED] = acc[b, ACC_REFLECTED]
    if acc[b, ACC_INSIDE] > ZERO:
        flag(fault, fault_value, b, FAULT_INSIDE, acc[b, ACC_INSIDE])
    if not wp.isfinite(body.v[b]):
        flag(fault, fault_value, b, FAULT_VELOCITY, body.v[b])
    if fault[b] == 0:
        sums[b, 0] = sums[b, 0] + bending
        sums[b, 1] = sums[b, 1] + acc[b, ACC_KINETIC]
    moved = int(0)
    if body.follow[b] == 1 and wp.isfinite(body.y[b]):
        moved = int(body.y[b] / h)   # truncated toward zero
    rows[b] = moved
    body.y[b] = body.y[b] - wp.float64(moved) * h
    body.shift[b] = body.shift[b] + wp.float64(moved) * h


@wp.kernel
def commit_body(active_next: wp.array2d(dtype=wp.int32),
                distance_next: wp.array2d(dtype=wp.float64), rows: wp.array(dtype=wp.int32),
                nx: int, h: wp.float64, x: wp.array(dtype=wp.vec2d),
                contour: wp.array2d(dtype=wp.vec2d), box: wp.array2d(dtype=wp.vec2d),
                margin: wp.float64, cutoff: wp.float64, status: wp.array(dtype=wp.int32),
                active: wp.array2d(dtype=wp.int32),
                distance: wp.array2d(dtype=wp.float64)):
    """The nodes' classification at the body's new place becomes creature b's state, moved
    down with the grid by rows[b] rows of nx nodes as commit_fluid moves the water; a node in a
    row that enters ahead is classified against the contour (given before the move, hence
    looked up rows h higher)."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    j = i + rows[b] * nx
    if j >= 0 and j < active.shape[1]:
        active[b, i] = active_next[b, j]
        distance[b, i] = distance_next[b, j]
    else:
        p = x[i] + wp.vec2d(ZERO, wp.float64(rows[b]) * h)
        classify(p, contour[b], box, margin, cutoff, distance, active, b, i)
