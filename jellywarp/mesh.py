"""The 3D bell: a frame's 2D contour revolved about the bell's axis into a closed triangle mesh
(paper sec. 6, "rotational extrusion and tessellation"), with optional seeded perturbations and
tentacles. NumPy only.

Coordinates are the run's, in metres: x across, y up (the bell's axis is vertical, at
x = axis), and z toward the viewer; the 2D simulation is the meridional plane z = 0.
"""

import numpy as np


class MeshError(ValueError):
    """A contour that cannot be revolved (it does not cross its axis twice)."""


def half_profile(contour: np.ndarray, axis: float) -> np.ndarray:
    """The part of the closed contour (M, 2) on the x > axis side, as (r, y) from the outer
    crossing of the axis (the exumbrella's apex) to the inner one (the subumbrella's), both
    with r = 0 exactly."""
    r = contour[:, 0] - axis
    m = len(contour)
    nxt = np.roll(np.arange(m), -1)
    crossing = np.nonzero((r > 0) != (r[nxt] > 0))[0]
    if len(crossing) != 2:
        raise MeshError(f"the contour crosses its axis x = {axis:.4g} m {len(crossing)} times; "
                        "a revolved bell needs exactly two crossings (its two apices)")

    def cut(k):   # where edge k -> k+1 meets r = 0
        f = r[k] / (r[k] - r[nxt[k]])
        return np.array([0.0, contour[k, 1] + f * (contour[nxt[k], 1] - contour[k, 1])])

    a, b = crossing
    # the chain after crossing a up to b lies on one side; take the one with r > 0
    chain = np.arange(a + 1, b + 1) if r[(a + 1) % m] > 0 else np.r_[np.arange(b + 1, m),
                                                                      np.arange(0, a + 1)]
    start, end = (a, b) if r[(a + 1) % m] > 0 else (b, a)
    points = np.vstack([cut(start), np.column_stack([r[chain], contour[chain, 1]]), cut(end)])
    if points[0, 1] < points[-1, 1]:
        points = points[::-1]
    return points


def revolve(profile: np.ndarray, segments: int = 64, axis: float = 0.0,
            perturbation: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (T, 3) of the profile (K, 2) of (r, y), first and last
    points on the axis, revolved through ``segments`` angles. Triangles wind so their normals
    (right-hand rule) point out of the body. ``perturbation`` > 0 scales the radius by
    1 + perturbation * a smooth seeded random function of the angle (the paper's random
    perturbations, off by default), the same for every frame of a given seed."""
    if segments < 3:
        raise MeshError(f"segments = {segments}: at least 3 are needed")
    k = len(profile)
    theta = 2 * np.pi * np.arange(segments) / segments
    scale = np.ones(segments)
    if perturbation > 0:
        rng = np.random.default_rng(seed)
        for order in range(2, 6):
            scale += perturbation / order * rng.normal() * np.cos(order * theta
                                                                   + rng.uniform(0, 2 * np.pi))
    ring = profile[1:-1]                                      # (K-2, 2), off the axis
    r = ring[:, 0][:, None] * scale[None, :]
    verts = np.empty((k - 2, segments, 3))
    verts[..., 0] = axis + r * np.cos(theta)[None, :]
    verts[..., 1] = ring[:, 1][:, None]
    verts[..., 2] = r * np.sin(theta)[None, :]
    verts = verts.reshape(-1, 3)
    top, bottom = len(verts), len(verts) + 1
    verts = np.vstack([verts, [axis, profile[0, 1], 0.0], [axis, profile[-1, 1], 0.0]])
    idx = lambda i, j: i * segments + j % segments  # noqa: E731
    tris = []
    for j in range(segments):
        tris.append((top, idx(0, j + 1), idx(0, j)))
        for i in range(k - 3):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
            tris += [(a, b, c), (a, c, d)]
        tris.append((bottom, idx(k - 3, j), idx(k - 3, j + 1)))
    tris = np.array(tris, dtype=np.int32)
    if signed_volume(verts, tris) < 0:     # the profile ran the other way round
        tris = tris[:, ::-1].copy()
    return verts, tris


def signed_volume(verts: np.ndarray, tris: np.ndarray) -> float:
    """Volume [m^3] enclosed by a closed mesh, positive when its normals point outward."""
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def check_closed_and_oriented(tris: np.ndarray) -> None:
    """Raise MeshError unless every edge is shared by exactly two triangles that traverse it in
    opposite directions (a closed, consistently oriented 2-manifold)."""
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    directed, counts = np.unique(edges, axis=0, return_counts=True)
    if (counts > 1).any():
        raise MeshError(f"{int((counts > 1).sum())} edges are traversed twice in the same "
                        "direction: the orientation is not consistent")
    keys = set(map(tuple, directed))
    missing = sum((b, a) not in keys for a, b in keys)
    if missing:
        raise MeshError(f"{missing} edges have no opposite half-edge: the mesh is not closed")


def vertex_normals(verts: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3) of an outward-oriented mesh."""
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    face = np.cross(b - a, c - a)
    n = np.zeros_like(verts)
    for k in range(3):
        np.add.at(n, tris[:, k], face)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def bell_mesh(contour: np.ndarray, axis: float, segments: int = 64, perturbation: float = 0.0,
              seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The closed bell mesh of one frame's world contour (M, 2) about x = axis."""
    return revolve(half_profile(contour, axis), segments, axis, perturbation, seed)


def tube(path: np.ndarray, radius: float, sides: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented tube of ``radius`` [m] along the polyline path (L, 3), capped
    at both ends: vertices and triangles."""
    tangent = np.gradient(path, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
    ref = np.where(np.abs(tangent[:, [1]]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(tangent, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(tangent, u)
    phi = 2 * np.pi * np.arange(sides) / sides
    rings = (path[:, None, :] + radius * (np.cos(phi)[None, :, None] * u[:, None, :]
                                           + np.sin(phi)[None, :, None] * v[:, None, :]))
    n = len(path)
    verts = np.vstack([rings.reshape(-1, 3), path[0], path[-1]])
    start, end = n * sides, n * sides + 1
    tris = []
    for i in range(n - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            tris += [(a, b + sides, b), (a, a + sides, b + sides)]
    for j in range(sides):
        tris.append((start, j, (j + 1) % sides))
        tris.append((end, (n - 1) * sides + (j + 1) % sides, (n - 1) * sides + j))
    tris = np.array(tris, dtype=np.int32)
    if signed_volume(verts, tris) < 0:
        tris = tris[:, ::-1].copy()
    return verts, tris


def merge(*meshes) -> tuple[np.ndarray, np.ndarray]:
    """One vertex and triangle array of several (verts, tris) meshes."""
    verts, tris, offset = [], [], 0
    for v, t in meshes:
        verts.append(v)
        tris.append(t + offset)
        offset += len(v)
    return np.vstack(verts), np.vstack(tris).astype(np.int32)


class Tentacles:
    """Tentacles hanging from the margin that follow the recorded flow: each is a chain of
    points in its own meridional plane, advected by the frame's 2D velocity (sampled at its
    (r, y), the flow being axisymmetric) plus a slow sinking (``sink`` [m/s], they are a little
    denser than water), kept below the margin (they do not enter the bell), then pulled back
    to fixed segment lengths from the root at the margin (follow-the-leader), so they trail
    the bell's wake."""

    def __init__(self, count: int, length: float, points: int = 12, seed: int = 0,
                 sink: float = 0.01):
        self.sink = sink
        rng = np.random.default_rng(seed)
        self.angles = 2 * np.pi * (np.arange(count) + 0.5 * rng.uniform(size=count)) / max(count, 1)
        self.segment = length / (points - 1)
        self.points = points
        self.chains = None     # (count, points, 2) of (r, y)

    def update(self, margin: np.ndarray, velocity, dt: float) -> None:
        """Advance by dt [s]: ``margin`` (2,) the margin's (r, y); ``velocity(p)`` (n, 2) ->
        (n, 2) the water's (u_r, u_y) at (r, y) points."""
        if self.chains is None:
            hang = margin[None, :] + np.outer(np.arange(self.points), [0.0, -self.segment])
            self.chains = np.repeat(hang[None], len(self.angles), axis=0)
            return
        flat = self.chains.reshape(-1, 2)
        moved = flat + dt * (velocity(flat) - [0.0, self.sink])
        self.chains = moved.reshape(self.chains.shape)
        self.chains[..., 1] = np.minimum(self.chains[..., 1], margin[1])
        self.chains[:, 0] = margin
        for i in range(1, self.points):
            d = self.chains[:, i] - self.chains[:, i - 1]
            length = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            self.chains[:, i] = self.chains[:, i - 1] + d / length * self.segment

    def meshes(self, axis: float, radius: float):
        """One closed tube mesh per tentacle, in world coordinates."""
        out = []
        for chain, a in zip(self.chains, self.angles):
            r = np.maximum(chain[:, 0], 0.0)
            path = np.column_stack([axis + r * np.cos(a), chain[:, 1], r * np.sin(a)])
            out.append(tube(path, radius))
        return out
