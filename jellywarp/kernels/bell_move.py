"""Warp kernels of the particles against a moved body and of the body's record (paper sec. 4
and 6, steps 5 and 6): the moved particles under it hidden, those that cross it reflected,
its wall samples for the remap, the nodes under it moving with it, the inside check, its part
of the step's record, and its nodes' classification moved with the grid. Conventions:
kernels/bell.py."""

import warp as wp

from .bell import Body, BodyParams, Stroke, box_distance, classify, place_of, stroke_row
from .fluid import flag
from .geometry import distance_to_segment, winding_number
from .layout import (ACC_INSIDE, ACC_KINETIC, ACC_PAPER_PRESSURE, ACC_PAPER_VISCOUS,
                     ACC_PRESSURE_X, ACC_REFLECTED, ACC_VISCOUS_X, ACC_VISCOUS_Y, BODY_MODULE,
                     FAULT_INSIDE, FAULT_VELOCITY, H_ADDED_MASS, H_BENDING_ENERGY, H_BODY_V,
                     H_BODY_Y, H_FORCE_PAPER_PRESSURE, H_FORCE_PAPER_VISCOUS,
                     H_FORCE_PRESSURE_X, H_FORCE_TOTAL, H_FORCE_VISCOUS, H_FORCE_VISCOUS_X,
                     H_FORCE_WALL, H_INSIDE, H_REFLECTED, HIDDEN, ONE, RUNNING, TWO, ZERO,
                     reflects_at)
from .structs import Presence, Progress


# --------------------------------------------------------------------------------------------
# The particles and the moved body: hiding, reflection, wall samples, the inside check
# --------------------------------------------------------------------------------------------
@wp.kernel(module=BODY_MODULE)
def hide_inactive(active: wp.array2d(dtype=wp.int32), status: wp.array(dtype=wp.int32),
                  x: wp.array2d(dtype=wp.vec2d)):
    """Nodes under the body carry no water: their moved particle is sent far from every node."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if active[b, i] == 0:
        x[b, i] = wp.vec2d(HIDDEN, HIDDEN)


@wp.kernel(module=BODY_MODULE)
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


@wp.kernel(module=BODY_MODULE)
def wall_samples(stroke: Stroke, body: Body, first: int, params: BodyParams,
                 progress: Progress, x: wp.array2d(dtype=wp.vec2d), u: wp.array2d(dtype=wp.vec2d)):
    """The moved body's wall elements as samples of the wall's velocity for the remap
    (no-slip): slot first + e holds element e of the next stroke row at the body's new place,
    with its normal deformation velocity plus the body's [m/s]; unused slots are hidden.

    A sample sits ``nudge`` [m] (a millionth of a spacing) off its edge into the water: exactly
    on the edge, whether the remap's crossing test hides it from the nodes beside it would be
    decided by the last bit of its position (it was, before: about half of them were hidden
    at random, and 1e-17 m changed the remapped velocity by 2e-3 m/s beside the bell).
    With ``slip`` = 1 every slot is hidden: the wall holds no tangential velocity (free slip;
    its normal velocity is the pressure's wall flux)."""
    step = progress.step
    nudge = params.sample_offset
    slip = params.slip_wall
    status = progress.status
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


@wp.kernel(module=BODY_MODULE)
def rest_positions(nodes: wp.array(dtype=wp.vec2d), active: wp.array2d(dtype=wp.int32),
                   stroke: Stroke, body: Body, first: int, params: BodyParams,
                   progress: Progress, x: wp.array2d(dtype=wp.vec2d)):
    """method.remap = mls2_increment: the samples at rest, slot for slot with the moved ones
    (before the body moves): the nodes (under the body now hidden) and the ghosts where they
    are, wall element e of this step's row at the body's place now, as wall_samples puts the
    next row's (hidden where either row has no element e)."""
    status = progress.status
    b, j = wp.tid()
    if status[b] != RUNNING:
        return
    if j < first:
        x[b, j] = nodes[j]
        if j < active.shape[1]:
            if active[b, j] == 0:
                x[b, j] = wp.vec2d(HIDDEN, HIDDEN)
        return
    e = j - first
    row = stroke_row(stroke, progress.step, b, 0)
    ahead = stroke_row(stroke, progress.step, b, 1)
    if params.slip_wall == 0 and e < stroke.wall_count[b, row] and e < stroke.wall_count[b, ahead]:
        x[b, j] = (stroke.wall_x[b, row, e] + place_of(body, b)
                   + stroke.wall_n[b, row, e] * params.sample_offset)
    else:
        x[b, j] = wp.vec2d(HIDDEN, HIDDEN)


@wp.kernel(module=BODY_MODULE)
def set_inactive_velocity(active: wp.array2d(dtype=wp.int32), body: Body,
                          status: wp.array(dtype=wp.int32), u: wp.array2d(dtype=wp.vec2d)):
    """Nodes under the body move with it [m/s]."""
    b, i = wp.tid()
    if status[b] != RUNNING:
        return
    if active[b, i] == 0:
        u[b, i] = wp.vec2d(ZERO, body.v[b])


@wp.kernel(module=BODY_MODULE)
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
@wp.kernel(module=BODY_MODULE)
def record_body(acc: wp.array2d(dtype=wp.float64), stroke: Stroke, body: Body,
                params: BodyParams, progress: Progress, sums: wp.array2d(dtype=wp.float64),
                rows: wp.array(dtype=wp.int32), history: wp.array3d(dtype=wp.float64)):
    """The body's part of creature b's step record (history columns H_BODY_Y on: its place in
    the world [m], velocity [m/s], added mass [kg/m], bending energy at the step's end, the
    implicit wall force and the eqs. 10-12 forces [N/m], particles inside and reflected, the
    wall pressure's x force, the viscous force of eq. 5's water-body pairs, the total); the
    checks (no particle inside, a finite velocity); the sums of eq. 13's time means (bending
    energy, the water's kinetic energy); and, when the grid follows the body, the whole rows
    it has moved (toward zero), taken off its place in the grid. A step that failed a check
    (here or before) adds nothing to the sums."""
    step = progress.step
    h = params.h
    status = progress.status
    fault = progress.fault
    fault_value = progress.fault_value
    b = wp.tid()
    if status[b] != RUNNING:
        return
    row = step[b] % history.shape[1]
    bending = stroke.bending[b, stroke_row(stroke, step, b, 1)]
    history[b, row, H_BODY_Y] = body.y[b] + body.shift[b]
    # a reflecting body keeps the reflected velocity; the record is the one it moved at
    history[b, row, H_BODY_V] = wp.where(reflects_at(params.reflecting, step[b]),
                                         body.v_implicit[b], body.v[b])
    history[b, row, H_ADDED_MASS] = body.added_mass[b]
    history[b, row, H_BENDING_ENERGY] = bending
    history[b, row, H_FORCE_WALL] = body.force_wall[b]
    history[b, row, H_FORCE_PAPER_PRESSURE] = acc[b, ACC_PAPER_PRESSURE]
    history[b, row, H_FORCE_PAPER_VISCOUS] = acc[b, ACC_PAPER_VISCOUS]
    history[b, row, H_INSIDE] = acc[b, ACC_INSIDE]
    history[b, row, H_REFLECTED] = acc[b, ACC_REFLECTED]
    history[b, row, H_FORCE_PRESSURE_X] = acc[b, ACC_PRESSURE_X]
    history[b, row, H_FORCE_VISCOUS] = acc[b, ACC_VISCOUS_Y]
    history[b, row, H_FORCE_VISCOUS_X] = acc[b, ACC_VISCOUS_X]
    history[b, row, H_FORCE_TOTAL] = body.force_wall[b] + acc[b, ACC_VISCOUS_Y]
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


@wp.kernel(module=BODY_MODULE)
def commit_body(after: Presence, rows: wp.array(dtype=wp.int32), nx: int,
                x: wp.array(dtype=wp.vec2d), box: wp.array2d(dtype=wp.vec2d),
                params: BodyParams, status: wp.array(dtype=wp.int32), now: Presence):
    """The nodes' classification at the body's new place becomes creature b's state, moved
    down with the grid by rows[b] rows of nx nodes as commit_fluid moves the water; a node in a
    row that enters ahead is classified against the contour (given before the move, hence
    looked up rows h higher)."""
    active_next = after.active
    distance_next = after.distance
    contour = after.contour
    h = params.h
    margin = params.margin
    cutoff = params.cutoff
    active = now.active
    distance = now.distance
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
