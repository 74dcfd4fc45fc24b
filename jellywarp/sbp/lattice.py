"""The water nodes around a body for the summation-by-parts projection: the cell-centre lattice
(x index fastest, as jellywarp.domain orders it), the nodes' water volumes, two Gauss points on
every edge of the body's polygon and E, the quadratic least-squares extrapolation of the water
nodes to them."""

import numpy as np
import scipy.sparse as sp

GAUSS = 0.5 * (1 + np.array([-1, 1]) / np.sqrt(3))       # two Gauss points on [0, 1]


def eq2(r, re):
    """Eq. 2's weight, dimensionless."""
    s = 2.0 * np.asarray(r) / re
    return np.where(s < 1, 2 - s * s, np.where(s < 2, (s - 2) ** 2, 0.0))


def lattice_n0_lambda(re=2.1):
    """n0 (eq. 3) and lambda (eq. 5, the lattice's sum w r^2 / sum w) of a uniform lattice of
    unit spacing at r_e = ``re`` in spacings (its 12 neighbours within 2.1)."""
    offsets = np.array([[1, 0], [1, 1], [2, 0]])
    w = eq2(np.linalg.norm(offsets, axis=1), re)
    n0 = w @ [4, 4, 4]
    return n0, (w * (offsets ** 2).sum(1)) @ [4, 4, 4] / n0


def segment_distance(p, a, b):
    """Distance from points p (P, 2) to the segments a-b (M, 2): (P, M)."""
    d = b - a
    t = np.clip(((p[:, None] - a[None]) * d[None]).sum(-1) / (d * d).sum(-1)[None], 0, 1)
    return np.linalg.norm(p[:, None] - a[None] - t[..., None] * d[None], axis=-1)


class Lattice:
    """The water nodes of an nx x ny cell-centre lattice of spacing h from ``lo`` and the body,
    a closed ``polygon`` (either orientation). Given a ``radius`` the body is taken for the
    circle about ``centre`` the polygon is inscribed in where a node's side or a segment's
    crossing is decided (the cylinder: fast, and exact enough at 8 sides a spacing), else the
    polygon itself (the bell: its thin margins). ``water`` (nx * ny,) bool: default the nodes
    outside the body. ``periodic``: the axes that wrap (the others are walls, mirror folds)."""

    def __init__(self, shape, h, polygon, lo=(0.0, 0.0), water=None, radius=None, centre=None,
                 periodic=(False, False)):
        self.shape, self.h = (int(shape[0]), int(shape[1])), float(h)
        self.lo = np.asarray(lo, dtype=float)
        self.size = np.array(self.shape) * self.h
        self.periodic = tuple(bool(p) for p in periodic)
        self.poly = np.asarray(polygon, dtype=float)
        self.ends = np.roll(self.poly, -1, 0)
        self.centre = self.poly.mean(0) if centre is None else np.asarray(centre, dtype=float)
        self.radius = radius
        if radius is not None:
            edge, lever = self.ends - self.poly, self.centre - self.poly
            self.inradius = float(np.min(np.abs(edge[:, 0] * lever[:, 1] - edge[:, 1]
                                                * lever[:, 0]) / np.linalg.norm(edge, axis=1)))
        nx, ny = self.shape
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
        allx = self.lo + np.stack([ix.ravel() + 0.5, iy.ravel() + 0.5], 1) * self.h
        dist_all = self.distance(allx)
        water = ~self.inside(allx) if water is None else np.asarray(water, dtype=bool)
        self.lattice = np.stack([ix.ravel(), iy.ravel()], 1)[water]
        self.x, self.water = allx[water], water
        self.index = -np.ones(nx * ny, int)
        self.index[np.where(water)[0]] = np.arange(water.sum())
        self.N = int(water.sum())
        self.dist = dist_all[water]                     # to the body's wall
        to_walls = [np.minimum(self.x[:, a] - self.lo[a], self.lo[a] + self.size[a]
                               - self.x[:, a]) for a in range(2) if not self.periodic[a]]
        self.wall_distance = np.minimum(self.dist, np.min(to_walls, axis=0)) if to_walls \
            else self.dist
        self.volumes(allx, dist_all)
        self.gauss_points()
        self.extrapolation()

    def distance(self, p, chunk=4096):
        """Distance from points p (P, 2) to the body's wall."""
        if self.radius is not None:
            return np.abs(np.linalg.norm(p - self.centre, axis=-1) - self.radius)
        return np.concatenate([segment_distance(p[k:k + chunk], self.poly, self.ends).min(1)
                               for k in range(0, len(p), chunk)] or [np.zeros(0)])

    def inside(self, p, chunk=4096):
        """Whether points p (..., 2) lie inside the body (even-odd rule on the polygon)."""
        if self.radius is not None:
            return np.linalg.norm(p - self.centre, axis=-1) < self.radius
        flat = p.reshape(-1, 2)
        out = []
        a, b = self.poly, self.ends
        for k in range(0, len(flat), chunk):
            x, y = flat[k:k + chunk, :1], flat[k:k + chunk, 1:]
            crosses = (a[:, 1] > y) != (b[:, 1] > y)
            xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / np.where(
                b[:, 1] == a[:, 1], 1.0, b[:, 1] - a[:, 1])
            out.append((crosses & (x < xs)).sum(1) % 2 == 1)
        return np.concatenate(out).reshape(p.shape[:-1])

    def volumes(self, allx, dist_all):
        """Each cell's water fraction (10 x 10 samples) times h^2; a cut cell whose node is dry
        gives its water to the nearest water node; then the three moments made exact by a
        correction on the cut cells (gradient.sbp_gradient's least-squares volumes start
        here)."""
        h = self.h
        V = np.where(self.water, h * h, 0.0)
        cut = np.where(dist_all < h)[0]
        s = (np.arange(10) + 0.5) / 10 - 0.5
        sub = np.stack(np.meshgrid(s, s, indexing="ij"), -1).reshape(-1, 2) * h
        V[cut] = (~self.inside(allx[cut, None, :] + sub[None])).mean(1) * h * h
        vol = V[self.water].copy()
        for c in np.where(~self.water & (V > 0))[0]:     # a dry node's water to its nearest
            vol[np.argmin(np.linalg.norm(self.x - allx[c], axis=1))] += V[c]
        # the exact moments of the polygonal water: the box's less the polygon's
        a, b = self.poly, self.ends
        cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
        signed = 0.5 * cross.sum()
        cx = ((a[:, 0] + b[:, 0]) * cross).sum() / (6 * signed)
        cy = ((a[:, 1] + b[:, 1]) * cross).sum() / (6 * signed)
        area, box = abs(signed), float(np.prod(self.size))
        middle = self.lo + self.size / 2
        target = np.array([box - area, box * middle[0] - area * cx, box * middle[1] - area * cy])
        near = np.where(self.dist < h)[0]
        scale = np.sqrt(area)
        basis = np.stack([np.ones(len(near)), (self.x[near, 0] - cx) / scale,
                          (self.x[near, 1] - cy) / scale], 1) * vol[near, None]
        moments = np.stack([np.ones(self.N), self.x[:, 0], self.x[:, 1]], 1)
        alpha = np.linalg.solve(moments[near].T @ basis, target - moments.T @ vol)
        vol[near] += basis @ alpha
        self.water_volume = vol        # sbp_gradient's start; self.V its least-squares volumes
        self.V = vol.copy()
        if vol.min() <= 0:
            raise ValueError("a water node's volume came out negative beside the body")

    def gauss_points(self):
        """Two Gauss points on each edge of the polygon, normals into the body (out of the
        water)."""
        a, t = self.poly, self.ends - self.poly
        ds = np.linalg.norm(t, axis=1)
        ccw = np.sign((a[:, 0] * self.ends[:, 1] - self.ends[:, 0] * a[:, 1]).sum())
        normal = ccw * np.stack([-t[:, 1], t[:, 0]], 1) / ds[:, None]
        self.q = (a[:, None] + GAUSS[None, :, None] * t[:, None]).reshape(-1, 2)
        self.w, self.nq = np.repeat(ds / 2, 2), np.repeat(normal, 2, 0)
        self.edge_of_q = np.repeat(np.arange(len(a)), 2)

    def visible(self, a, b, chunk=4096):
        """Whether the segments a-b (..., 2) cross no edge of the body (for the circle: miss
        its polygon's inscribed circle)."""
        if self.radius is not None:
            d = b - a
            t = np.clip(((self.centre - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300),
                        0, 1)
            closest = a + t[..., None] * d
            return np.linalg.norm(closest - self.centre, axis=-1) >= self.inradius * (1 - 1e-12)
        a, b = np.broadcast_arrays(a, b)
        shape = a.shape[:-1]
        a, b = a.reshape(-1, 2), b.reshape(-1, 2)
        p, q = self.poly, self.ends

        def side(o, u, v):      # orientation of (o, u, v), broadcast (K, M)
            return np.sign((u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1])
                           - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0]))
        out = []
        for k in range(0, len(a), chunk):
            s0, s1 = a[k:k + chunk, None], b[k:k + chunk, None]
            e0, e1 = p[None], q[None]
            hit = ((side(s0, s1, e0) * side(s0, s1, e1) <= 0)
                   & (side(e0, e1, s0) * side(e0, e1, s1) <= 0))
            out.append(~hit.any(1))
        return np.concatenate(out).reshape(shape)

    def neighbour(self, cells):
        """The water node at lattice cells (..., 2), wrapped along the periodic axes (-1 where
        it is dry or beyond a wall)."""
        cells = np.array(cells)
        ok = np.ones(cells.shape[:-1], bool)
        for a in range(2):
            n = self.shape[a]
            if self.periodic[a]:
                cells[..., a] %= n
            else:
                ok &= (cells[..., a] >= 0) & (cells[..., a] < n)
        flat = np.where(ok, cells[..., 1] * self.shape[0] + cells[..., 0], 0)
        return np.where(ok, self.index[flat], -1)

    def extrapolation(self, radii=(3.0, 4.0, 5.0)):
        """E (Q x N): each Gauss point's value from the quadratic weighted least-squares fit
        through the visible water nodes within radii[0] h (the next radius where those nodes
        do not determine a quadratic: two rows of nodes only, say)."""
        h = self.h
        base = np.floor((self.q - self.lo) / h - 0.5).astype(int)
        k = np.arange(-5, 7)
        cand = base[:, None, None, :] + np.stack(np.meshgrid(k, k, indexing="ij"), -1)[None]
        cand = cand.reshape(len(self.q), -1, 2)
        node = self.neighbour(cand)
        xj = self.lo + (cand + 0.5) * h                 # unwrapped across a periodic side
        r = (xj - self.q[:, None]) / h
        start = self.q[:, None] + 1e-7 * (xj - self.q[:, None])    # off its own edge
        seen = (node >= 0) & self.visible(start, xj)
        P = np.stack([np.ones(r.shape[:2]), r[..., 0], r[..., 1], r[..., 0] ** 2,
                      r[..., 0] * r[..., 1], r[..., 1] ** 2], -1)
        e = None
        for radius in radii:
            wgt = np.where(seen, eq2(np.linalg.norm(r, axis=-1), radius), 0.0)
            M = np.einsum("qk,qka,qkb->qab", wgt, P, P)
            good = np.linalg.cond(M) < 1e8
            M[~good] = np.eye(6)
            coef = np.linalg.solve(M, np.eye(6)[None, :, :1].repeat(len(M), 0))[..., 0]
            fit = np.einsum("qa,qka,qk->qk", coef, P, wgt)
            e = np.where(good[:, None], fit, np.nan) if e is None else np.where(
                np.isnan(e[:, :1]) & good[:, None], fit, e)
        if np.isnan(e).any():
            raise ValueError("a wall point sees too few water nodes for a quadratic")
        rows = np.repeat(np.arange(len(self.q)), e.shape[1])
        self.E = sp.csr_matrix((e.ravel(), (rows, np.maximum(node, 0).ravel())),
                               shape=(len(self.q), self.N))
        self.E.eliminate_zeros()
