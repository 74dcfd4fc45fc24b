"""Warp kernels of the bodies of a batch against the node grid (paper sec. 4 and 6;
docs/design.md, "Adding a body"): where each creature's body is, which nodes and pairs it
takes out of the water, the wall flux and pressure of the implicit coupling, the eqs. 10-12
force, the body's move, the reflection of particles off it, its wall samples for the remap,
and its record.

A contour is a closed polygon of M vertices (float64 ``vec2d``, counter-clockwise), edge k
running from vertex k to vertex (k + 1) mod M. Creature b's contour at its step k is row
``k mod length[b]`` of its stroke table (computed once per run, jellywarp.stroke) in the body
frame, placed at ``origin[b] + (0, y[b])`` in the grid. Wall elements are the pieces of at most
h/2 of the contour's edges (at most Mw per creature; unused slots past ``wall_count``).
Kernels are launched over (B, N), (B, Mw) or B and return at once for a creature that is not
running. They allocate nothing and import nothing of jellywarp. This file holds the structs
and the placement; kernels/bell_coupling.py the implicit coupling and the eqs. 10-12 force,
kernels/bell_move.py the particles against the moved body and the body's record.
"""

import warp as wp

from .geometry import contour_distance, crosses_contour, winding_number
from .layout import BODY_MODULE, FAULT_STENCIL, ONE, RUNNING, ZERO
from .fluid import flag
from .operators import weight
from .structs import Presence, Progress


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
    offset: wp.array2d(dtype=wp.float64)     # (B, Mw) the stencil's mean distance off it [m]
    dpdn_a: wp.array2d(dtype=wp.float64)     # (B, Mw) the wall's dP/dn, V-free [Pa/m]
    dpdn_b: wp.array2d(dtype=wp.float64)     # (B, Mw) and per unit V [Pa s/m^2]


@wp.func
def stroke_row(stroke: Stroke, step: wp.array(dtype=wp.int32), b: int, ahead: int) -> int:
    """Row of creature b's stroke table for its step + ``ahead``."""
    return (step[b] + ahead) % stroke.length[b]


@wp.func
def place_of(body: Body, b: int) -> wp.vec2d:
    """Body frame -> grid: the offset of creature b's body [m]."""
    return body.origin[b] + wp.vec2d(ZERO, body.y[b])


@wp.struct
class BodyParams:
    """The batch's settings of its bodies against the grid (the same for every creature)."""

    re_base: wp.float64        # the base effective radius: the wall stencils' reach [m]
    wall_pressure: int         # method.wall_interpolation: 0 shepard, 1 linear, 2 neumann
    slip_wall: int             # 1: no wall samples (a free-slip body)
    h: wp.float64              # node spacing [m]
    rho: wp.float64            # water density [kg/m^3]
    cell_area: wp.float64      # area of a node's cell [m^2]
    reach: wp.float64          # nodes farther than this from the contour keep all pairs [m]
    margin: wp.float64         # nodes closer than this to it are inactive [m]
    cutoff: wp.float64         # node distances are exact within it [m]
    sample_offset: wp.float64  # how far off its edge a wall sample sits [m]
    viscous_pairs: int         # eq. 5's water-body pairs: 0 measured, 1 acting, 2 the wall at its
                               # own distance (kernels.wall_viscosity)
    nu: wp.float64             # kinematic viscosity [m^2/s]
    hydrostatic: wp.vec2d      # f_w, the body force the hydrostatic pressure balances [m/s^2]
    body_force: wp.vec2d       # f, the whole body force on the water (periodic axes too) [m/s^2]
    reflecting: int            # 1: free bodies carry 2 V** - V_n at odd steps (the reflection)


# --------------------------------------------------------------------------------------------
# Placement: the contour, the nodes and pairs it takes, the wall stencils
# --------------------------------------------------------------------------------------------
@wp.kernel(module=BODY_MODULE)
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


@wp.kernel(module=BODY_MODULE)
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


@wp.kernel(module=BODY_MODULE)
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


@wp.kernel(module=BODY_MODULE)
def wall_stencil(grid: wp.uint64, grid_points: wp.array(dtype=wp.vec3),
                 x: wp.array(dtype=wp.vec2d), presence: Presence, stroke: Stroke, body: Body,
                 params: BodyParams, progress: Progress, wall: Wall):
    """Interpolation stencil of creature b's wall element e (on the contour, outward normal
    n_e): the water nodes i within ``radius`` [m] that see it from the water side (the segment
    from x_i to x_e + 1e-6 radius n_e crosses no edge), weighted by eq. 2 and normalised to sum
    to one (Shepard); with ``linear`` = 1 (method.wall_interpolation = linear), the pressure's
    made linearly exact (``linear_weights``). Also the stencil's mean distance off the wall,
    delta_e = sum_i psi_ie (x_i - x_e).n_e, where the Shepard average lies
    (``wall_pressure_force`` with ``linear`` = 2, neumann, carries it to the wall). An element
    that sees no water node is a fault (the body is too close to a wall or thinner than the
    node spacing).

    By default the same weights psi_ie carry node pressures to the wall (P_e = sum_i psi_ie P_i)
    and wall fluxes to the nodes (their adjoint), so the pressure's work on the bell and the
    volume the bell displaces are one and the same sum (see wall_source and
    wall_pressure_force); the linear pressure weights, and the neumann correction, give that up.
    """
    active = presence.active
    contour = presence.contour
    radius = params.re_base
    linear = params.wall_pressure
    step = progress.step
    status = progress.status
    fault = progress.fault
    fault_value = progress.fault_value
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
    offset = ZERO
    for s in range(n):
        wall.psi[b, e, s] = wall.psi[b, e, s] / total
        wall.psi_force[b, e, s] = wall.psi[b, e, s]
        away = x[wall.index[b, e, s]] - xe
        offset += wall.psi[b, e, s] * wp.dot(away, stroke.wall_n[b, row, e])
    wall.offset[b, e] = offset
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
