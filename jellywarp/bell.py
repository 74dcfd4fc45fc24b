"""The bell's cross-section (paper sec. 3): two hemi-ellipse curves joined at the margins.

The exumbrella (outer curve) has semi-axes (a, b) = (diameter / 2, height); the subumbrella
(inner curve) has (a - t, b - t), t the thickness; both are centred on the axis at the level of
the margin, the opening facing -y. The closed contour runs counter-clockwise: outer curve from
the right margin over the apex to the left margin, the left margin edge, the inner curve back,
the right margin edge. Everything here is NumPy, in metres, in the bell's own frame (margin
centre at the origin).
"""

from dataclasses import dataclass

import numpy as np

from jellywarp.rbf import anchors, gait_phase, stroke_map


class BellError(ValueError):
    """A bell that cannot exist; the message names the key and what is allowed."""


@dataclass(frozen=True)
class BellShape:
    diameter: float   # m, across the margin of the exumbrella
    height: float     # m, margin to apex of the exumbrella
    thickness: float  # m, exumbrella to subumbrella
    nodes: int = 40   # nodes of the closed piecewise-linear contour

    def check(self) -> None:
        if self.diameter <= 0 or self.height <= 0 or self.thickness <= 0:
            raise BellError(f"bell.diameter, bell.height and bell.thickness must be positive "
                            f"(got {self.diameter}, {self.height}, {self.thickness})")
        if self.thickness >= min(self.height, self.diameter / 2):
            raise BellError(f"bell.thickness = {self.thickness}: must be below bell.height = "
                            f"{self.height} and below half of bell.diameter = {self.diameter}")
        if self.nodes < 8:
            raise BellError(f"bell.nodes = {self.nodes}: at least 8 nodes are needed")


def rest_contour(shape: BellShape, samples: int = 2000) -> np.ndarray:
    """The closed rest contour, resampled evenly to ``shape.nodes`` points, (M, 2) [m], CCW."""
    shape.check()
    a, b, t = shape.diameter / 2, shape.height, shape.thickness
    theta = np.linspace(0.0, np.pi, samples)
    outer = np.stack([a * np.cos(theta), b * np.sin(theta)], axis=1)
    inner = np.stack([(a - t) * np.cos(theta[::-1]), (b - t) * np.sin(theta[::-1])], axis=1)
    dense = np.concatenate([outer, inner])
    return resample_polyline(dense, shape.nodes)


def polygon_area(p: np.ndarray) -> float:
    """Signed area of a closed polygon (M, 2) [m^2], positive when counter-clockwise."""
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def self_intersects(p: np.ndarray) -> bool:
    """Whether two non-adjacent edges of the closed polygon p (M, 2) cross (a folded contour)."""
    a, b = p, np.roll(p, -1, axis=0)
    d = b - a

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    # edge i against edge j: each one's ends on opposite sides of the other's line
    s1 = cross(d[:, None], a[None, :] - a[:, None])
    s2 = cross(d[:, None], b[None, :] - a[:, None])
    s3 = cross(d[None, :], a[:, None] - a[None, :])
    s4 = cross(d[None, :], b[:, None] - a[None, :])
    hit = (s1 * s2 < 0) & (s3 * s4 < 0)
    m = len(p)
    i, j = np.indices((m, m))
    adjacent = (np.abs(i - j) <= 1) | (np.abs(i - j) == m - 1)
    return bool((hit & ~adjacent).any())


def resample_polyline(p: np.ndarray, n: int) -> np.ndarray:
    """n points evenly spaced by arc length along the closed polyline p (M, 2), from p[0]."""
    closed = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.arange(n) * s[-1] / n
    return np.stack([np.interp(target, s, closed[:, k]) for k in range(2)], axis=1)


def cardinal_spline(p: np.ndarray, samples_per_segment: int = 16,
                    tension: float = 0.0) -> np.ndarray:
    """A closed cardinal spline through the points p (M, 2), densely sampled (sec. 6, step 3).

    Tension 0 is the Catmull-Rom spline: tangents (p[i+1] - p[i-1]) (1 - tension) / 2.
    Returns (M * samples_per_segment, 2), the curve starting at p[0].
    """
    m = (1.0 - tension) / 2.0 * (np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0))
    u = np.arange(samples_per_segment) / samples_per_segment
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    p1, m1 = np.roll(p, -1, axis=0), np.roll(m, -1, axis=0)
    curve = (h00[None, :, None] * p[:, None] + h10[None, :, None] * m[:, None]
             + h01[None, :, None] * p1[:, None] + h11[None, :, None] * m1[:, None])
    return curve.reshape(-1, 2)


def resample_contour(p: np.ndarray, n: int | None = None) -> np.ndarray:
    """Fit a cardinal spline through the displaced nodes and resample it evenly (sec. 6, step 3)."""
    return resample_polyline(cardinal_spline(p), len(p) if n is None else n)


def outward_normals(p: np.ndarray) -> np.ndarray:
    """Unit normals of a CCW closed contour at its nodes, pointing out of the body (into water)."""
    tangent = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)


def edge_normals(p: np.ndarray) -> np.ndarray:
    """Unit normals of the edges p[k] -> p[k+1] of a CCW closed contour, out of the body."""
    edge = np.roll(p, -1, axis=0) - p
    return np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1)[:, None]


def normal_part(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(v.n) n for rows of v and unit normals n: the deformation velocity of re-inserted wall
    nodes, whose tangential part is only their sliding along the contour (sec. 4)."""
    return n * np.einsum("ij,ij->i", v, n)[:, None]


def tangential_part(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """v - (v.n) n for rows of v and unit normals n."""
    return v - normal_part(v, n)


def keep_area(p: np.ndarray, area: float, iterations: int = 3) -> np.ndarray:
    """Offset the contour along its normals so it encloses ``area`` again (the mesoglea is
    incompressible): a uniform offset d changes the area by about d * perimeter."""
    q = p.copy()
    for _ in range(iterations):
        perimeter = float(np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1).sum())
        q = q + outward_normals(q) * ((area - polygon_area(q)) / perimeter)
    return q


class Kinematics:
    """A body's prescribed stroke in its own frame: ``contour(t)`` (M, 2) [m] over a cycle of
    ``period`` [s], and what the run derives from it. ``bending_energy(t)`` is NaN where the
    stroke has no thin-plate map to define it (a replayed one)."""

    period: float

    def contour(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def bending_energy(self, t: float) -> float:
        return float("nan")

    def wall_velocity(self, t: float, dt: float) -> np.ndarray:
        """(M, 2) normal velocity [m/s] of the contour nodes over the step t -> t + dt."""
        now = self.contour(t)
        return normal_part((self.contour(t + dt) - now) / dt, outward_normals(now))

    def max_normal_speed(self, samples: int = 400) -> float:
        """Largest normal speed of a contour node over one cycle [m/s]."""
        dt = self.period / samples
        return max(float(np.abs(np.linalg.norm(self.wall_velocity(k * dt, dt), axis=1)).max())
                   for k in range(samples))


class BellKinematics(Kinematics):
    """The prescribed stroke of a bell (sec. 3 and 6, steps 2-3), in the bell's own frame.

    At gait phase s the contour is the evenly resampled ellipse contour E mapped by P + s f(P)
    (the thin-plate map is linear in its heights, so phase s is s times the full-contraction
    map), fitted with a cardinal spline, resampled evenly from the same start node, and offset
    along its normals to keep E's area. Phase 0 goes the same way (``rest``), so the stroke
    has no jump where a cycle starts. The bending energy at phase s is s^2 times that of the
    full map.

    The nodes are re-inserted evenly every step (sec. 6, step 3), so they slide along the
    contour: only the normal part of their velocity belongs to the bell's motion (the paper
    discards the tangential part, sec. 4); ``wall_velocity`` and ``max_normal_speed`` keep the
    normal part alone.
    """

    def __init__(self, bell):
        self.bell = bell
        self.shape = BellShape(bell.diameter, bell.height, bell.thickness, bell.nodes)
        self.ellipse = rest_contour(self.shape)
        self.area = polygon_area(self.ellipse)
        apex_outer = np.array([0.0, bell.height])
        apex_inner = np.array([0.0, bell.height - bell.thickness])
        self.map = stroke_map(anchors(self.ellipse, apex_outer, apex_inner),
                              np.array(bell.rest_controls), np.array(bell.contracted_controls))
        self._full = self.map.displacement(self.ellipse)
        self.full_bending_energy = self.map.bending_energy()
        self.period = bell.t_cont + bell.t_exp
        self.rest = self.contour_at_phase(0.0)
        self._material = cardinal_spline(self.ellipse)   # material points, densely
        self._material_full = self.map.displacement(self._material)

    def phase(self, t: float) -> float:
        return gait_phase(t, self.bell.t_cont, self.bell.t_exp)

    def contour_at_phase(self, s: float) -> np.ndarray:
        """(M, 2) contour [m] at phase s in [0, 1]."""
        return keep_area(resample_contour(self.ellipse + s * self._full), self.area)

    def contour(self, t: float) -> np.ndarray:
        return self.contour_at_phase(self.phase(t))

    def bending_energy(self, t: float) -> float:
        """h^T A^-1 h of the deformation at time t (sec. 5), dimensionless."""
        return self.phase(t) ** 2 * self.full_bending_energy

    def material_velocity(self, t: float, dt: float, points: np.ndarray) -> np.ndarray:
        """(n, 2) velocity [m/s] over the step t -> t + dt of the bell's material points
        nearest to ``points`` (n, 2) on the contour at t: a material point P of the rest
        contour sits at P + s f(P) at phase s, so it moves by (s(t + dt) - s(t)) f(P)."""
        s0, s1 = self.phase(t), self.phase(t + dt)
        placed = self._material + s0 * self._material_full
        nearest = np.argmin(((points[:, None, :] - placed[None, :, :]) ** 2).sum(-1), axis=1)
        return (s1 - s0) / dt * self._material_full[nearest]
