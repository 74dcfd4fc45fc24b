"""Plane geometry for kernels: segment distance and intersection, in float64 (functions only)."""

import warp as wp

ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))


@wp.func
def distance_to_segment(p: wp.vec2d, a: wp.vec2d, b: wp.vec2d) -> wp.float64:
    """Euclidean distance [m] from p to the segment ab."""
    ab = b - a
    t = wp.dot(p - a, ab) / wp.max(wp.dot(ab, ab), wp.float64(1.0e-300))
    t = wp.clamp(t, ZERO, ONE)
    return wp.length(p - (a + ab * t))


@wp.func
def cross2(a: wp.vec2d, b: wp.vec2d) -> wp.float64:
    return a[0] * b[1] - a[1] * b[0]


@wp.func
def segments_cross(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d) -> bool:
    """True when the closed segments pq and ab intersect (touching counts). Segments whose
    bounding boxes are apart are rejected first (most edges of a contour, for a short pair)."""
    if wp.max(p[0], q[0]) < wp.min(a[0], b[0]) or wp.min(p[0], q[0]) > wp.max(a[0], b[0]):
        return False
    if wp.max(p[1], q[1]) < wp.min(a[1], b[1]) or wp.min(p[1], q[1]) > wp.max(a[1], b[1]):
        return False
    d1 = cross2(b - a, p - a)
    d2 = cross2(b - a, q - a)
    d3 = cross2(q - p, a - p)
    d4 = cross2(q - p, b - p)
    if ((d1 > ZERO and d2 < ZERO) or (d1 < ZERO and d2 > ZERO)) and (
            (d3 > ZERO and d4 < ZERO) or (d3 < ZERO and d4 > ZERO)):
        return True
    # collinear or touching cases: an end point on the other segment
    if d1 == ZERO and distance_to_segment(p, a, b) == ZERO:
        return True
    if d2 == ZERO and distance_to_segment(q, a, b) == ZERO:
        return True
    if d3 == ZERO and distance_to_segment(a, p, q) == ZERO:
        return True
    if d4 == ZERO and distance_to_segment(b, p, q) == ZERO:
        return True
    return False


@wp.func
def crosses_contour(p: wp.vec2d, q: wp.vec2d, contour: wp.array(dtype=wp.vec2d)) -> bool:
    """True when the segment pq meets any edge of the closed polygon ``contour``."""
    m = contour.shape[0]
    for e in range(m):
        if segments_cross(p, q, contour[e], contour[(e + 1) % m]):
            return True
    return False


@wp.func
def contour_distance(p: wp.vec2d, contour: wp.array(dtype=wp.vec2d)) -> wp.float64:
    """Distance [m] from p to the closed polygon ``contour`` (its nearest edge)."""
    m = contour.shape[0]
    d = wp.float64(1.0e300)
    for k in range(m):
        d = wp.min(d, distance_to_segment(p, contour[k], contour[(k + 1) % m]))
    return d


@wp.func
def winding_number(p: wp.vec2d, contour: wp.array(dtype=wp.vec2d)) -> int:
    """Winding number of the closed polygon ``contour`` about p (non-zero: p is inside)."""
    m = contour.shape[0]
    winding = int(0)
    for k in range(m):
        a = contour[k]
        b = contour[(k + 1) % m]
        if a[1] <= p[1]:
            if b[1] > p[1] and cross2(b - a, p - a) > ZERO:
                winding += 1
        elif b[1] <= p[1] and cross2(b - a, p - a) < ZERO:
            winding -= 1
    return winding
