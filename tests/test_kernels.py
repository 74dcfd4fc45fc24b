"""Kernels against a brute-force NumPy reference and against analytic values (eqs. 2-5, 7, 9)."""

import numpy as np
import warp as wp

from jellywarp.bodies import empty_presence
from jellywarp.kernels import fluid as K
from jellywarp.kernels import operators as KO
from jellywarp.kernels import remap as KR
from jellywarp.kernels.structs import BoxWalls, Grid


def weight_np(r, re):
    """Eq. 2, brute force."""
    s = 2.0 * r / re
    return np.where(s < 1, 2 - s**2, np.where(s < 2, (s - 2) ** 2, 0.0))


class Cloud:
    """Points on device with neighbour lists, r_e, n0 and lambda built by the kernels."""

    def __init__(self, pts, re_base, device, target=0, re_max=None, continuum=False):
        self.pts = pts
        n = len(pts)
        self.device = device
        self.x = wp.array(pts, dtype=wp.vec2d, device=device)
        self.gp = wp.zeros(n, dtype=wp.vec3, device=device)
        wp.launch(K.to_grid_points, n, [self.x, self.gp], device=device)
        self.grid = wp.HashGrid(32, 32, 1, device=device)
        self.grid.build(self.gp, radius=float(re_base))
        self.re = wp.zeros(n, dtype=wp.float64, device=device)
        wp.launch(KO.effective_radius, n, [self.grid.id, self.gp, self.x, re_base,
                                           re_max or re_base, float(target), self.re],
                  device=device)
        self.nbr = wp.zeros((n, 64), dtype=wp.int32, device=device)
        self.count = wp.zeros(n, dtype=wp.int32, device=device)
        overflow = wp.zeros(1, dtype=wp.int32, device=device)
        wp.launch(KO.find_neighbours, n, [self.grid.id, self.gp, self.x, self.re, self.nbr,
                                          self.count, overflow], device=device)
        assert overflow.numpy()[0] == 0
        self.n0 = wp.zeros(n, dtype=wp.float64, device=device)
        wp.launch(KO.number_density, n, [self.x, self.re, self.nbr, self.count, self.n0],
                  device=device)
        self.lam = wp.zeros(n, dtype=wp.float64, device=device)
        wp.launch(KO.laplacian_lambda, n, [self.x, self.re, self.nbr, self.count, int(continuum),
                                           self.lam], device=device)
        self.tables = grid_struct(self.x, self.re, self.nbr, self.count, self.n0, self.lam)

    def neighbour_sets(self):
        nbr, count = self.nbr.numpy(), self.count.numpy()
        return [set(nbr[i, : count[i]].tolist()) for i in range(len(self.pts))]

    def apply(self, kernel, field, dtype_out, cut=None):
        """The operator ``kernel`` on one creature's ``field`` (n,) or (n, 2), its pairs cut by
        ``cut`` (n, W) when given (the Laplacian reads the cloud's own lambda)."""
        n = len(self.pts)
        dtype_in = wp.vec2d if field.ndim == 2 else wp.float64
        f = wp.array(field[None], dtype=dtype_in, device=self.device)
        out = wp.zeros((1, n), dtype=dtype_out, device=self.device)
        mask = np.zeros((0, 0, 0), dtype=np.uint8) if cut is None else cut[None].astype(np.uint8)
        cut_d = wp.array(mask, dtype=wp.uint8, device=self.device)
        args = [self.tables, cut_d, f]
        if kernel is KO.divergence:
            args.append(wp.zeros(1, dtype=wp.int32, device=self.device))
        wp.launch(kernel, (1, n), args + [out], device=self.device)
        return out.numpy()[0]


def grid_struct(x, re, nbr, count, n0, lam) -> Grid:
    """The operators' Grid struct of a test's own arrays."""
    grid = Grid()
    grid.x, grid.re, grid.nbr, grid.count, grid.n0, grid.lam = x, re, nbr, count, n0, lam
    return grid


def jittered_lattice(n, h, jitter, rng):
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    pts = np.stack([i.ravel(), j.ravel()], axis=1) * h
    return pts + rng.uniform(-jitter, jitter, pts.shape) * h


def brute_force(pts, re):
    """Pairwise distances, neighbour mask (r < r_e[i], j != i) and weights of node i's row."""
    d = pts[None, :, :] - pts[:, None, :]
    r = np.linalg.norm(d, axis=2)
    mask = (r < re[:, None]) & ~np.eye(len(pts), dtype=bool)
    w = np.where(mask, weight_np(r, re[:, None]), 0.0)
    return d, r, mask, w


def interior(pts, h, n, margin):
    lo, hi = margin * h, (n - 1 - margin) * h
    return np.all((pts > lo) & (pts < hi), axis=1)


@wp.kernel
def eval_weight(r: wp.array(dtype=wp.float64), re: wp.float64, out: wp.array(dtype=wp.float64)):
    i = wp.tid()
    out[i] = KO.weight(r[i], re)


def test_weight_function_matches_eq2(device):
    r = np.linspace(0, 3, 301)
    out = wp.zeros(len(r), dtype=wp.float64, device=device)
    wp.launch(eval_weight, len(r), [wp.array(r, dtype=wp.float64, device=device), 2.1, out],
              device=device)
    np.testing.assert_allclose(out.numpy(), weight_np(r, 2.1), rtol=0, atol=1e-14)
    # continuous at r_e/2 and zero from r_e on
    assert abs(weight_np(np.array([1.05]), 2.1)[0] - 1.0) < 1e-12


def test_neighbours_and_density_match_brute_force(device, rng):
    h, n = 0.01, 20
    pts = jittered_lattice(n, h, 0.3, rng)
    cloud = Cloud(pts, 2.1 * h, device)
    re = cloud.re.numpy()
    _, r, mask, w = brute_force(pts, re)
    got = cloud.neighbour_sets()
    for i in range(len(pts)):
        assert got[i] == set(np.nonzero(mask[i])[0].tolist()), f"neighbours of point {i}"
    np.testing.assert_allclose(cloud.n0.numpy(), w.sum(axis=1), rtol=1e-13)
    lam = (w * r**2).sum(axis=1) / w.sum(axis=1)
    np.testing.assert_allclose(cloud.lam.numpy(), lam, rtol=1e-13)


def test_effective_radius_evens_out_neighbour_counts(device, rng):
    """Near the edge of a cloud r_e grows so nodes see about the interior count (sec. 6, step 1)."""
    h, n = 0.01, 24
    pts = jittered_lattice(n, h, 0.0, rng)
    fixed = Cloud(pts, 2.1 * h, device)
    target = 12  # interior lattice count at 2.1 spacings
    grown = Cloud(pts, 2.1 * h, device, target=target, re_max=3.5 * h)
    c_fixed, c_grown = fixed.count.numpy(), grown.count.numpy()
    inner = interior(pts, h, n, 2.5)
    assert np.all(c_fixed[inner] == target) and np.all(grown.re.numpy()[inner] == 2.1 * h)
    edge = ~inner
    assert c_fixed[edge].min() < 6
    assert c_grown[edge].min() >= 0.6 * target
    assert np.abs(c_grown - target).mean() < np.abs(c_fixed - target).mean() / 2


def test_operators_match_brute_force(device, rng):
    """Eqs. 4, 5, 7 of the kernels against a NumPy transcription on a jittered cloud."""
    h, n = 0.01, 16
    pts = jittered_lattice(n, h, 0.25, rng)
    cloud = Cloud(pts, 2.6 * h, device)
    re, n0, lam = cloud.re.numpy(), cloud.n0.numpy(), cloud.lam.numpy()
    d, r, mask, w = brute_force(pts, re)
    r2 = np.where(mask, r**2, 1.0)
    phi = np.sin(40 * pts[:, 0]) + pts[:, 1] ** 2 * 30
    vel = np.stack([np.cos(30 * pts[:, 1]), pts[:, 0] * pts[:, 1] * 50], axis=1)

    dphi = phi[None, :] - phi[:, None]
    grad_ref = 2 / n0[:, None] * np.einsum("ij,ijk->ik", dphi * w / r2, d)
    du = vel[None, :, :] - vel[:, None, :]
    lap_ref = 4 / (lam * n0)[:, None] * np.einsum("ij,ijk->ik", w, du)
    div_ref = 2 / n0 * np.einsum("ij,ij->i", w / r2, np.einsum("ijk,ijk->ij", du, d))

    np.testing.assert_allclose(cloud.apply(KO.gradient, phi, wp.vec2d), grad_ref, rtol=1e-11,
                               atol=1e-9)
    np.testing.assert_allclose(cloud.apply(KO.laplacian, vel, wp.vec2d), lap_ref,
                               rtol=1e-11, atol=1e-7)
    np.testing.assert_allclose(cloud.apply(KO.divergence, vel, wp.float64), div_ref, rtol=1e-11,
                               atol=1e-9)


def test_a_cut_mask_leaves_its_pairs_out_of_every_operator(device, rng):
    """Eqs. 4, 5, 7 with pairs cut by a creature's mask equal the brute-force sums without
    those pairs (n0 and lambda stay the uncut ones)."""
    h, n = 0.01, 14
    pts = jittered_lattice(n, h, 0.2, rng)
    cloud = Cloud(pts, 2.6 * h, device)
    re, n0, lam = cloud.re.numpy(), cloud.n0.numpy(), cloud.lam.numpy()
    nbr, count = cloud.nbr.numpy(), cloud.count.numpy()
    cut = (rng.uniform(size=nbr.shape) < 0.3).astype(np.uint8)
    d, r, mask, w = brute_force(pts, re)
    kept = np.zeros_like(mask)
    for i in range(len(pts)):
        for k in range(count[i]):
            kept[i, nbr[i, k]] = not cut[i, k]
    w = np.where(kept, w, 0.0)
    r2 = np.where(mask, r**2, 1.0)
    phi = np.sin(40 * pts[:, 0]) + pts[:, 1]
    vel = np.stack([np.cos(30 * pts[:, 1]), pts[:, 0] * pts[:, 1] * 50], axis=1)
    dphi = phi[None, :] - phi[:, None]
    du = vel[None, :, :] - vel[:, None, :]
    grad_ref = 2 / n0[:, None] * np.einsum("ij,ijk->ik", dphi * w / r2, d)
    lap_ref = 4 / (lam * n0)[:, None] * np.einsum("ij,ijk->ik", w, du)
    div_ref = 2 / n0 * np.einsum("ij,ij->i", w / r2, np.einsum("ijk,ijk->ij", du, d))
    np.testing.assert_allclose(cloud.apply(KO.gradient, phi, wp.vec2d, cut=cut), grad_ref,
                               rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(cloud.apply(KO.laplacian, vel, wp.vec2d, cut=cut),
                               lap_ref, rtol=1e-11, atol=1e-7)
    np.testing.assert_allclose(cloud.apply(KO.divergence, vel, wp.float64, cut=cut), div_ref,
                               rtol=1e-11, atol=1e-9)


def _polynomial_errors(device, rng, jitter):
    """Relative errors away from the cloud's edge of grad(3x - 2y + 1) = (3, -2),
    lap(x^2 + 2y^2) = 6 and div(x^2 + 2y^2, xy) = 3x."""
    h, n = 0.01, 20
    pts = jittered_lattice(n, h, jitter, rng)
    cloud = Cloud(pts, 2.1 * h, device)
    inner = interior(pts, h, n, 3.0)
    x, y = pts[:, 0], pts[:, 1]
    g = cloud.apply(KO.gradient, 3 * x - 2 * y + 1, wp.vec2d)[inner]
    vel = np.stack([x**2 + 2 * y**2, x * y], axis=1)
    lap = cloud.apply(KO.laplacian, vel, wp.vec2d)[inner]
    div = cloud.apply(KO.divergence, vel, wp.float64)[inner]
    return dict(grad=np.linalg.norm(g - [3.0, -2.0], axis=1) / np.sqrt(13.0),
                lap=np.abs(lap - [6.0, 0.0]).max(axis=1) / 6.0,
                div=np.abs(div - 3 * x[inner]) / np.abs(3 * x[inner]).max())


def test_operators_are_exact_for_polynomials_on_the_lattice(device, rng):
    """On the regular node grid (where the step applies them) eqs. 4, 5, 7 are exact for linear
    (gradient, divergence) and quadratic (Laplacian, lattice lambda) fields, by symmetry."""
    for name, err in _polynomial_errors(device, rng, 0.0).items():
        assert err.max() < 1e-9, name


def test_operators_on_a_jittered_lattice_err_in_proportion_to_the_jitter(device, rng):
    """Off the lattice the MPS operators are not consistent: gradient and divergence err by about
    half the jitter (in spacings), the Laplacian by about six times it (measured: 2% jitter gives
    1.0%, 0.7% and 12% mean errors). The step applies them on the lattice only; this pins the
    known behaviour so a change to it shows."""
    small = _polynomial_errors(device, rng, 0.02)
    large = _polynomial_errors(device, rng, 0.05)
    for name, bound in (("grad", 0.6), ("div", 0.6), ("lap", 8.0)):
        assert small[name].mean() < bound * 0.02, name
        assert large[name].mean() < bound * 0.05, name
        assert 1.5 < large[name].mean() / small[name].mean() < 4.0, name


def test_continuum_lambda_overweights_the_laplacian(device, rng):
    """The paper's 31/140 r_e^2 is 1.33x smaller than the lattice value at r_e = 2.1 spacings."""
    h, n = 0.01, 16
    pts = jittered_lattice(n, h, 0.0, rng)
    lattice = Cloud(pts, 2.1 * h, device)
    paper = Cloud(pts, 2.1 * h, device, continuum=True)
    inner = interior(pts, h, n, 3.0)
    ratio = lattice.lam.numpy()[inner] / paper.lam.numpy()[inner]
    np.testing.assert_allclose(ratio, 1.33, atol=0.01)
    vel = np.stack([pts[:, 0] ** 2, 0 * pts[:, 0]], axis=1)   # lap = (2, 0)
    lap = paper.apply(KO.laplacian, vel, wp.vec2d)[inner]
    np.testing.assert_allclose(lap[:, 0], 2.0 * ratio, rtol=1e-9)


def _remap(device, kernel, pts, vel, nodes, radius, creatures=1):
    """Remap samples (creatures x S) onto nodes; creature b's samples are pts[b]."""
    pts = np.asarray(pts).reshape(creatures, -1, 2)
    vel = np.asarray(vel).reshape(creatures, -1, 2)
    s = pts.shape[1]
    x = wp.array(pts.reshape(-1, 2), dtype=wp.vec2d, device=device)
    gp = wp.zeros(len(x), dtype=wp.vec3, device=device)
    wp.launch(K.to_grid_points, len(x), [x, gp], device=device)
    grid = wp.HashGrid(32, 32, 1, device=device)
    groups = np.repeat(np.arange(creatures, dtype=np.int32), s)
    grid.build(gp, radius=float(radius), groups=wp.array(groups, dtype=wp.int32, device=device))
    out = wp.zeros((creatures, len(nodes)), dtype=wp.vec2d, device=device)
    wp.launch(kernel, (creatures, len(nodes)),
              [grid.id, x, wp.array(vel.reshape(-1, 2), dtype=wp.vec2d, device=device),
               wp.array(nodes, dtype=wp.vec2d, device=device), radius,
               empty_presence(creatures, device),
               wp.zeros(creatures, dtype=wp.int32, device=device), out], device=device)
    return out.numpy() if creatures > 1 else out.numpy()[0]


def test_remap_mls2_is_exact_for_quadratics_and_shepard_is_not(device, rng):
    h, n = 0.01, 20
    nodes = jittered_lattice(n, h, 0.0, rng)
    moved = nodes + rng.uniform(-0.3, 0.3, nodes.shape) * h
    inner = interior(nodes, h, n, 3.0)

    def field(p):
        x, y = p[:, 0] / h, p[:, 1] / h
        return np.stack([0.5 + 0.1 * x - 0.03 * y + 0.02 * x * x - 0.01 * x * y,
                         -1 + 0.04 * y * y + 0.01 * x], axis=1)

    exact = field(nodes)[inner]
    mls = _remap(device, KR.remap_mls2, moved, field(moved), nodes, 2.1 * h)[inner]
    np.testing.assert_allclose(mls, exact, rtol=0, atol=1e-10)
    shep = _remap(device, KR.remap_shepard, moved, field(moved), nodes, 2.1 * h)[inner]
    assert np.abs(shep - exact).max() > 1e-3
    const = _remap(device, KR.remap_shepard, moved, np.ones_like(moved), nodes, 2.1 * h)
    np.testing.assert_allclose(const, 1.0, rtol=1e-14)


def test_remap_of_a_batch_sees_only_its_own_creature(device, rng):
    """Three creatures' samples in one hash grid, overlapping in space (the creature is the
    grid's group): each remaps as it would alone, to the last bit."""
    h, n = 0.01, 12
    nodes = jittered_lattice(n, h, 0.0, rng)
    moved = [nodes + rng.uniform(-0.3, 0.3, nodes.shape) * h for _ in range(3)]
    vel = [rng.normal(size=nodes.shape) for _ in range(3)]
    for kernel in (KR.remap_mls2, KR.remap_shepard):
        together = _remap(device, kernel, moved, vel, nodes, 2.1 * h, creatures=3)
        for b in range(3):
            alone = _remap(device, kernel, moved[b], vel[b], nodes, 2.1 * h)
            np.testing.assert_array_equal(together[b], alone)


def test_advect_reflects_at_walls_and_leaves_periodic_sides_to_the_images(device):
    """Two creatures, the second at twice the first's dt; a frozen third is left alone."""
    x = np.array([[0.05, 0.5], [0.95, 0.5], [0.5, 0.02], [0.5, 0.97]])
    u = np.array([[-0.1, 0.0], [0.1, 0.0], [0.0, -0.04], [0.0, 0.05]])
    xd = wp.array(x, dtype=wp.vec2d, device=device)
    ud = wp.array(np.stack([u, u / 2, u]), dtype=wp.vec2d, device=device)
    xn = wp.zeros((3, 4), dtype=wp.vec2d, device=device)
    un = wp.zeros((3, 4), dtype=wp.vec2d, device=device)
    dt = wp.array([1.0, 2.0, 1.0], dtype=wp.float64, device=device)
    status = wp.array([0, 0, 1], dtype=wp.int32, device=device)
    walls = BoxWalls()
    walls.lo, walls.hi = wp.vec2d(0.0, 0.0), wp.vec2d(1.0, 1.0)
    walls.periodic_x, walls.periodic_y = 1, 0
    steps = wp.zeros(3, dtype=wp.int32, device=device)
    wp.launch(K.advect_in_box, (3, 4), [xd, ud, ud, dt, walls, 0, wp.vec2d(0.0, 0.0), steps,
                                        status, xn, un],
              device=device)
    for b in range(2):
        np.testing.assert_allclose(xn.numpy()[b], [[-0.05, 0.5], [1.05, 0.5], [0.5, 0.02],
                                                   [0.5, 0.98]], atol=1e-14)
        np.testing.assert_allclose(un.numpy()[b] * (b + 1),
                                   [[-0.1, 0], [0.1, 0], [0, 0.04], [0, -0.05]], atol=1e-14)
    assert not xn.numpy()[2].any()
