"""A body's prescribed stroke as tables, computed once per run (paper sec. 3 and 6, steps 2-3).

The stroke does not depend on the flow: the contour at every step, its wall elements (the
pieces of at most h/2 of its edges that carry pressure to the body and its flux to the water),
their normal deformation velocities and the bending energy are tabulated once, for all the
creatures of a batch together, and uploaded once; the step indexes the tables by its step
count. A periodic stroke needs one cycle of rows (the table wraps); a stroke whose cycle is not
a whole number of steps, one row per step of the run.

Everything here is NumPy in the body's own frame [m]; :func:`upload` packs B tables into the
device struct ``jellywarp.kernels.bell.Stroke``.
"""

from dataclasses import dataclass

import numpy as np
import warp as wp

from jellywarp.bell import edge_normals, normal_part, polygon_area, tangential_part
from jellywarp.kernels import bell as KB


@dataclass
class StrokeTable:
    """One body's stroke over ``rows`` steps of dt: row k is the step at t = k dt.

    contour (L, M, 2) vertices [m]; edge_velocity (L, M, 2) the normal part of each edge
    midpoint's velocity from row k to row k + 1 [m/s]; wall_x, wall_n (L, Mw, 2), wall_ds,
    (L, Mw), wall_v (L, Mw, 2): the wall elements of row k (midpoints, outward normals, lengths,
    normal deformation velocities toward row k + 1), ``wall_count[k]`` of them; bending (L,)
    the bending energy at row k. Row k + 1 of the last row is row 0 (a periodic table) or the
    last row itself (one row per step, the run never reaching past it)."""

    contour: np.ndarray
    edge_velocity: np.ndarray
    wall_x: np.ndarray
    wall_n: np.ndarray
    wall_ds: np.ndarray
    wall_v: np.ndarray
    wall_count: np.ndarray
    bending: np.ndarray

    @property
    def rows(self) -> int:
        return len(self.contour)

    @property
    def area(self) -> float:
        """Area of the body at row 0 [m^2] (per unit depth)."""
        return polygon_area(self.contour[0])


def wall_elements(contour: np.ndarray, spacing: float):
    """Each edge of the closed contour cut into equal pieces no longer than ``spacing`` [m]:
    midpoints (Mw, 2), outward unit normals (Mw, 2), lengths (Mw,), and for each piece its edge
    and its fraction along it (to interpolate node velocities). The pieces lie exactly on the
    contour, so their count depends on its shape only (not on where it sits)."""
    edge = np.roll(contour, -1, axis=0) - contour
    length = np.linalg.norm(edge, axis=1)
    pieces = np.maximum(1, np.ceil(length / spacing - 1e-9).astype(int))
    k = np.repeat(np.arange(len(contour)), pieces)
    j = np.concatenate([np.arange(p) for p in pieces])
    frac = (j + 0.5) / pieces[k]
    mid = contour[k] + frac[:, None] * edge[k]
    return mid, edge_normals(contour)[k], length[k] / pieces[k], k, frac


def edge_velocity(now: np.ndarray, later: np.ndarray, dt: float, edge: np.ndarray,
                  frac: np.ndarray) -> np.ndarray:
    """Velocity [m/s] of points at ``frac`` along contour edges ``edge``, from the contour's
    node positions now and dt later (the deformation velocity of wall elements)."""
    v = (later - now) / dt
    f = frac[:, None]
    return (1 - f) * v[edge] + f * v[(edge + 1) % len(v)]


def tabulate(shape, dt: float, rows: int, wall_spacing: float, periodic: bool,
             bending=None, material=None) -> StrokeTable:
    """The table of a body whose body-frame contour at time t is ``shape(t)`` (M, 2), over
    ``rows`` steps of ``dt`` [s]; ``bending(t)`` its bending energy (0 if None); wall elements
    at most ``wall_spacing`` [m] long. The nodes are re-inserted evenly every step, so they
    slide along the contour: only the normal part of their velocity is kept (sec. 4). With
    ``material(t, dt, points)`` -> (n, 2), the velocity of the body's material points at
    ``points``, the wall elements' velocities get its tangential part (their normal part, and
    so the wall's flux, is unchanged)."""
    contours = np.array([shape(k * dt) for k in range(rows)])
    following = np.roll(contours, -1, axis=0) if periodic else np.concatenate(
        [contours[1:], contours[-1:]])
    m = contours.shape[1]
    elements = [wall_elements(c, wall_spacing) for c in contours]
    capacity = max(len(e[0]) for e in elements)
    wall_x = np.zeros((rows, capacity, 2))
    wall_n = np.zeros((rows, capacity, 2))
    wall_ds = np.zeros((rows, capacity))
    wall_v = np.zeros((rows, capacity, 2))
    edge_v = np.zeros((rows, m, 2))
    mid = np.full(m, 0.5)
    for k, ((x, n, ds, edge, frac), now, later) in enumerate(zip(elements, contours, following)):
        c = len(x)
        wall_x[k, :c], wall_n[k, :c], wall_ds[k, :c] = x, n, ds
        wall_v[k, :c] = normal_part(edge_velocity(now, later, dt, edge, frac), n)
        if material is not None:
            wall_v[k, :c] += tangential_part(material(k * dt, dt, x), n)
        edge_v[k] = normal_part(edge_velocity(now, later, dt, np.arange(m), mid),
                                edge_normals(now))
    energy = np.array([bending(k * dt) if bending else 0.0 for k in range(rows)])
    return StrokeTable(contours, edge_v, wall_x, wall_n, wall_ds, wall_v,
                       np.array([len(e[0]) for e in elements], dtype=np.int32), energy)


def rigid(contour: np.ndarray, wall_spacing: float) -> StrokeTable:
    """The one-row table of a body that never deforms."""
    c = np.asarray(contour, dtype=np.float64)
    return tabulate(lambda t: c, 1.0, 1, wall_spacing, periodic=True)


def upload(tables: list, device) -> "KB.Stroke":
    """B tables padded to the longest and widest, as the device struct the kernels read."""
    b = len(tables)
    rows = max(t.rows for t in tables)
    m = tables[0].contour.shape[1]
    if any(t.contour.shape[1] != m for t in tables):
        raise ValueError("the bodies of a batch must have contours of the same node count")
    mw = max(t.wall_x.shape[1] for t in tables)

    def padded(name, shape):
        out = np.zeros((b,) + shape)
        for i, t in enumerate(tables):
            a = getattr(t, name)
            out[(i,) + tuple(slice(0, s) for s in a.shape)] = a
        return out

    def padded_box(corner):   # each row's bounding box; padding rows repeat the last
        out = np.zeros((b, rows, 2))
        for i, t in enumerate(tables):
            box = corner(t.contour, axis=1)
            out[i, : t.rows], out[i, t.rows:] = box, box[-1]
        return out

    vec = dict(dtype=wp.vec2d, device=device)
    s = KB.Stroke()
    s.contour = wp.array(padded("contour", (rows, m, 2)), **vec)
    s.edge_velocity = wp.array(padded("edge_velocity", (rows, m, 2)), **vec)
    s.wall_x = wp.array(padded("wall_x", (rows, mw, 2)), **vec)
    s.wall_n = wp.array(padded("wall_n", (rows, mw, 2)), **vec)
    s.wall_ds = wp.array(padded("wall_ds", (rows, mw)), dtype=wp.float64, device=device)
    s.wall_v = wp.array(padded("wall_v", (rows, mw, 2)), **vec)
    s.wall_count = wp.array(padded("wall_count", (rows,)).astype(np.int32), dtype=wp.int32,
                            device=device)
    s.bending = wp.array(padded("bending", (rows,)), dtype=wp.float64, device=device)
    s.box_lo = wp.array(padded_box(np.min), **vec)
    s.box_hi = wp.array(padded_box(np.max), **vec)
    s.length = wp.array(np.array([t.rows for t in tables], dtype=np.int32), dtype=wp.int32,
                        device=device)
    return s


def circle(radius: float, n: int) -> np.ndarray:
    """A CCW polygon of n vertices on a circle of ``radius`` [m] about the origin."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return radius * np.stack([np.cos(t), np.sin(t)], axis=1)


def confinement_factor(radius: float, box: float) -> float:
    """Added mass of a cylinder centred in a square box over rho pi R^2, estimated as that of a
    circular container of the same area (b = box / sqrt(pi)): (b^2 + R^2) / (b^2 - R^2). The
    inscribed (b = box/2) and circumscribed (b = box/sqrt 2) circles bound it."""
    b2 = box * box / np.pi
    return (b2 + radius**2) / (b2 - radius**2)
