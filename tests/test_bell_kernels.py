"""Bell geometry kernels against brute-force NumPy (point in polygon, distance, crossing pairs)."""

import numpy as np
import warp as wp
from matplotlib.path import Path as MplPath

from jellywarp.bell import BellShape, rest_contour
from jellywarp.kernels import bell as KB
from jellywarp.kernels import fluid as K


def _grid(n, lo, hi):
    s = np.linspace(lo, hi, n)
    gx, gy = np.meshgrid(s, s)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0, 1)
    return np.linalg.norm(p[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)


def _crosses(p, q, a, b):
    """Does segment pq meet any edge ab (touching counts: a pair through a vertex is cut too)?"""
    def orient(u, v, w):
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1])
                       - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))
    o1, o2, o3, o4 = orient(a, b, p), orient(a, b, q), orient(p, q, a), orient(p, q, b)
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    collinear = (o1 == 0) & (o2 == 0)
    lo = np.maximum(np.minimum(a, b), np.minimum(p, q))
    hi = np.minimum(np.maximum(a, b), np.maximum(p, q))
    overlap = np.all(lo <= hi, axis=-1)
    return bool(np.any(proper & (~collinear | overlap)))


def test_classify_nodes_matches_point_in_polygon_and_distance(device):
    contour = rest_contour(BellShape(0.10, 0.03, 0.008, nodes=40)) + [0.1, 0.08]
    x = _grid(60, 0.0, 0.2) + 1e-7   # off the vertices
    margin = 0.3 * 0.2 / 60
    active = wp.zeros(len(x), dtype=wp.int32, device=device)
    dist = wp.zeros(len(x), dtype=wp.float64, device=device)
    wp.launch(KB.classify_nodes, len(x), [wp.array(x, dtype=wp.vec2d, device=device),
                                          wp.array(contour, dtype=wp.vec2d, device=device),
                                          margin, active, dist], device=device)
    inside = MplPath(contour).contains_points(x)
    d_ref = _segment_distance(x, contour, np.roll(contour, -1, axis=0))
    np.testing.assert_allclose(dist.numpy(), d_ref, rtol=1e-12, atol=1e-15)
    expected = ~inside & (d_ref >= margin)
    assert inside.sum() > 20
    np.testing.assert_array_equal(active.numpy().astype(bool), expected)


def test_no_neighbour_pair_crosses_the_bell_after_pruning(device):
    h = 0.2 / 60
    contour = rest_contour(BellShape(0.10, 0.03, 0.008, nodes=40)) + [0.1, 0.08]
    pts = _grid(60, h / 2, 0.2 - h / 2)
    n = len(pts)
    x = wp.array(pts, dtype=wp.vec2d, device=device)
    gp = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(K.to_grid_points, n, [x, gp], device=device)
    grid = wp.HashGrid(64, 64, 1, device=device)
    grid.build(gp, radius=float(2.1 * h))
    re = wp.full(n, 2.1 * h, dtype=wp.float64, device=device)
    nbr = wp.zeros((n, 32), dtype=wp.int32, device=device)
    count = wp.zeros(n, dtype=wp.int32, device=device)
    overflow = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(K.find_neighbours, n, [grid.id, gp, x, re, nbr, count, overflow], device=device)
    before = [set(r[:c]) for r, c in zip(nbr.numpy(), count.numpy())]
    active = wp.zeros(n, dtype=wp.int32, device=device)
    dist = wp.zeros(n, dtype=wp.float64, device=device)
    c = wp.array(contour, dtype=wp.vec2d, device=device)
    wp.launch(KB.classify_nodes, n, [x, c, 0.0, active, dist], device=device)
    everyone = wp.full(n, 1, dtype=wp.int32, device=device)
    wp.launch(KB.prune_crossing_pairs, n, [x, c, 2.2 * h, dist, everyone, nbr, count],
              device=device)
    after = [set(r[:k]) for r, k in zip(nbr.numpy(), count.numpy())]
    a, b = contour, np.roll(contour, -1, axis=0)
    dropped = 0
    for i in range(n):
        for j in before[i]:
            crosses = _crosses(pts[i], pts[j], a, b)
            assert (j in after[i]) == (not crosses), (i, j)
            dropped += crosses
    assert dropped > 100


def test_wall_stencil_sees_the_water_side_and_its_scatter_is_the_adjoint(device, rng):
    """Stencils against brute force; sum_i P_i S(f)_i A = sum_k P_k f_k to round-off."""
    h = 0.2 / 50
    theta = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    contour = 0.1 + 0.025 * np.stack([np.cos(theta), np.sin(theta)], axis=1)   # a cylinder
    edge = np.roll(contour, -1, axis=0) - contour
    wall = contour + 0.5 * edge                                                 # edge midpoints
    normals = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pts = _grid(50, h / 2, 0.2 - h / 2)
    n = len(pts)
    x = wp.array(pts, dtype=wp.vec2d, device=device)
    c = wp.array(contour, dtype=wp.vec2d, device=device)
    active = wp.zeros(n, dtype=wp.int32, device=device)
    dist = wp.zeros(n, dtype=wp.float64, device=device)
    wp.launch(KB.classify_nodes, n, [x, c, 0.3 * h, active, dist], device=device)
    gp = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(K.to_grid_points, n, [x, gp], device=device)
    grid = wp.HashGrid(64, 64, 1, device=device)
    grid.build(gp, radius=float(2.1 * h))
    m = len(wall)
    index = wp.zeros((m, 32), dtype=wp.int32, device=device)
    psi = wp.zeros((m, 32), dtype=wp.float64, device=device)
    count = wp.zeros(m, dtype=wp.int32, device=device)
    wp.launch(KB.wall_stencil, m, [grid.id, gp, x, active, n, c,
                                   wp.array(wall, dtype=wp.vec2d, device=device),
                                   wp.array(normals, dtype=wp.vec2d, device=device),
                                   2.1 * h, index, psi, count], device=device)
    idx, w, cnt = index.numpy(), psi.numpy(), count.numpy()
    act = active.numpy().astype(bool)
    a, b = contour, np.roll(contour, -1, axis=0)
    for k in range(m):
        seen = wall[k] + normals[k] * 2.1 * h * 1e-6
        near = np.nonzero(act & (np.linalg.norm(pts - wall[k], axis=1) < 2.1 * h))[0]
        expect = {i for i in near if not _crosses(pts[i], seen, a, b)}
        assert set(idx[k, :cnt[k]]) == expect
        assert cnt[k] >= 3 and abs(w[k, :cnt[k]].sum() - 1) < 1e-13
        assert np.all(MplPath(contour).contains_points(pts[idx[k, :cnt[k]]]) == False)  # noqa: E712

    pressure = rng.normal(size=n)
    flux = rng.normal(size=m)
    p_wall = wp.zeros(m, dtype=wp.float64, device=device)
    wp.launch(KB.wall_pressure, m, [index, psi, count, wp.array(pressure, dtype=wp.float64,
                                                                  device=device), p_wall],
              device=device)
    source = wp.zeros(n, dtype=wp.float64, device=device)
    wp.launch(KB.scatter_wall_flux, m, [index, psi, count,
                                        wp.array(flux, dtype=wp.float64, device=device), h * h,
                                        source], device=device)
    lhs = np.dot(pressure, source.numpy()) * h * h
    rhs = np.dot(p_wall.numpy(), flux)
    assert abs(lhs - rhs) < 1e-12 * np.abs(p_wall.numpy() * flux).sum()
    assert abs(source.numpy().sum() * h * h - flux.sum()) < 1e-12 * np.abs(flux).sum()
    ones = wp.array(np.ones(n), dtype=wp.float64, device=device)
    wp.launch(KB.wall_pressure, m, [index, psi, count, ones, p_wall], device=device)
    np.testing.assert_allclose(p_wall.numpy(), 1.0, rtol=1e-13)


def test_reflection_mirrors_particles_out_of_the_bell_and_reverses_their_normal_speed(device, rng):
    """Particles inside the contour are mirrored across the nearest edge (NumPy transcription
    where the mirror lands outside) and leave it; their velocity relative to that edge's own
    velocity keeps its tangential part and has its normal part reversed to point out;
    particles outside are untouched."""
    contour = rest_contour(BellShape(0.1, 0.03, 0.008, 40))
    x = rng.uniform([-0.06, -0.01], [0.06, 0.04], size=(4000, 2))
    u = rng.normal(scale=0.05, size=x.shape)
    edge_v = rng.normal(scale=0.02, size=(len(contour), 2))
    inside = MplPath(contour).contains_points(x)
    assert inside.sum() > 50
    xd, ud = wp.array(x, dtype=wp.vec2d, device=device), wp.array(u, dtype=wp.vec2d, device=device)
    count = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(KB.reflect_off_contour, len(x), [xd, ud, wp.array(contour, dtype=wp.vec2d,
                                                                 device=device),
                                               wp.array(edge_v, dtype=wp.vec2d, device=device),
                                               count], device=device)
    xo, uo = xd.numpy(), ud.numpy()
    assert count.numpy()[0] == inside.sum()
    np.testing.assert_array_equal(xo[~inside], x[~inside])
    np.testing.assert_array_equal(uo[~inside], u[~inside])
    assert not MplPath(contour).contains_points(xo).any()
    a, b = contour, np.roll(contour, -1, axis=0)
    mirrored = 0
    for i in np.nonzero(inside)[0]:
        ab = b - a
        t = np.clip(((x[i] - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
        k = np.argmin(np.linalg.norm(x[i] - (a + t[:, None] * ab), axis=1))
        n = np.array([ab[k, 1], -ab[k, 0]]) / np.linalg.norm(ab[k])
        c = a[k] + t[k] * ab[k]
        q = x[i] + 2 * np.dot(c - x[i], n) * n
        if not MplPath(contour).contains_point(q):
            np.testing.assert_allclose(xo[i], q, atol=1e-12)
            mirrored += 1
        rel, rel_out = u[i] - edge_v[k], uo[i] - edge_v[k]
        vn = np.dot(rel, n)
        np.testing.assert_allclose(rel_out, rel - 2 * min(vn, 0.0) * n, atol=1e-12)
    assert mirrored > 0.8 * inside.sum()
