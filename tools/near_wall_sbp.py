"""A host prototype of a projection beside the wall that is consistent and a contraction at once:
a gradient with the summation-by-parts property on the cut lattice, and the divergence its
adjoint (issue 18, item 2). tools/sbp_step.py runs it inside the code's step.

    python tools/near_wall_sbp.py check --grids 50,100,200 [--offset 0.37] [--interior compact]
    python tools/near_wall_sbp.py added-mass --grids 50,100,200,400 [--offset 0.37] [...]

The cylinder of the coupling cases (D = 5 cm) in the walled 20 cm box, nodes at the cell
centres of an n x n lattice, the water the nodes outside the body; the box's walls fold the
lattice as the code's ghosts do (P even across them). The gradient is G = V^-1 Q with

    Q = S + B / 2,   B = E^T W N E,

E the quadratic least-squares extrapolation of the water nodes to the wall's Gauss points (two
on every edge of the body's polygon), W their weights, N their normals out of the water, and S
antisymmetric on the pairs the body does not cut: eq. 4's pair weights (2 h^2 w(r) r / (n0 r^2),
r_e = 2.1 h) away from the body; within 4 h of it, pairs out to 3.1 h whose weights and the
nodes' volumes V come from one least-squares problem: G exact on 1, x and y at every node there
(equality constraints), as close to exact on quadratics as the pairs allow (the rows' second
moments in the V^-1 norm), plus 0.1 times the weights' change (by 1 / w) and the volumes'
change from the cells' water fractions. Then

    V D u = -(Q_x^T u_x + Q_y^T u_y) + E^T W (n . u_wall)

is exact on linear fields too (it is V G . u plus a penalty on E u - u_wall), and the water's
momentum changes by exactly minus the pressure force on the body: sum_i V_i (G p)_i =
sum_q w_q n_q (E p)_q. Pressure: K phi = -(V D u*), u** = u* - G phi, phi = dt p / rho, with K
symmetric, K >= D G's part and K = D G on the rows within 2 h of the wall, so that the
projection's gain is at most 1 in the water's energy and D u** = 0 there exactly:
interior = "wide": K = D G plus a penalty on p_j - p_i - r.(G_i p + G_j p)/2 over the pairs
farther than 5 h from every wall (the collocated lattice's checkerboard; 70-odd entries a row);
interior = "compact": D G weighted by chi blended into eq. 9's compact lattice Laplacian
weighted by 1 - chi (chi = 1 within 5 h of the body, 0 beyond 7 h; 17-23 entries a row).

``check``: the identities' residual, the gradient's, divergence's and D G's error on smooth
fields within 1 h and 1-3 h of the cylinder (relative to the field's largest value, as
tools/near_wall_fit.py's), the projection of a gradient field beside the wall at rest (exactly
phi = p, u** = 0), the largest gain (power iteration in the V-norm) and the divergence left by
projecting a random field within 2 h. ``added-mass``: the cylinder given a unit velocity from
rest in one step: m_a = rho d^T K^-1 d (d = E^T W n_y), against the panel method's for the same
box and polygon.
"""

import argparse
import sys
import time

import numpy as np
import scipy.sparse as sp
import scikits.umfpack as umfpack
import scipy.sparse.linalg as spl

from jellywarp import potential

BOX, R, RHO = 0.2, 0.025, 1000.0
GAUSS = 0.5 * (1 + np.array([-1, 1]) / np.sqrt(3))       # two Gauss points on [0, 1]


def eq2(r, re):
    """Eq. 2's weight, dimensionless."""
    s = 2.0 * np.asarray(r) / re
    return np.where(s < 1, 2 - s * s, np.where(s < 2, (s - 2) ** 2, 0.0))


def segment_distance(p, a, b):
    """Distance from points p (P, 2) to the segments a-b (M, 2): (P, M)."""
    d = b - a
    t = np.clip(((p[:, None] - a[None]) * d[None]).sum(-1) / (d * d).sum(-1)[None], 0, 1)
    return np.linalg.norm(p[:, None] - a[None] - t[..., None] * d[None], axis=-1)


class Lattice:
    """The water nodes around a body, their volumes, the walls' Gauss points and the
    extrapolation E to them. The body is a closed polygon; given a ``radius`` it is taken for
    the circle it is inscribed in where a node's side or a segment's crossing is decided
    (the cylinder: fast and exact enough at 8 sides a spacing), else the polygon itself (the
    bell: its thin margins)."""

    def __init__(self, n, centre, polygon=None, water=None, radius=R):
        """n x n nodes at the cell centres (x index fastest, as jellywarp.domain orders them);
        the body ``polygon`` (either orientation; default the circle of ``radius`` at ``centre``
        at 8 sides a spacing); ``water`` (n * n,) bool, default the nodes outside the body."""
        h = self.h = BOX / n
        self.centre, self.radius = np.asarray(centre, dtype=float), radius
        if polygon is None:
            polygon = potential.polygon_circle(radius, int(np.ceil(8 * 2 * np.pi * radius / h)),
                                               centre)
        self.poly = np.asarray(polygon, dtype=float)
        self.ends = np.roll(self.poly, -1, 0)
        if radius is not None:
            edge, lever = self.ends - self.poly, self.centre - self.poly
            self.inradius = float(np.min(np.abs(edge[:, 0] * lever[:, 1] - edge[:, 1]
                                                * lever[:, 0]) / np.linalg.norm(edge, axis=1)))
        ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
        allx = np.stack([(ix.ravel() + 0.5) * h, (iy.ravel() + 0.5) * h], 1)
        dist_all = self.distance(allx)
        water = ~self.inside(allx) if water is None else np.asarray(water, dtype=bool)
        self.lattice = np.stack([ix.ravel(), iy.ravel()], 1)[water]
        self.x = allx[water]
        self.water = water
        self.index = -np.ones(n * n, int)
        self.index[np.where(water)[0]] = np.arange(water.sum())
        self.n, self.N = n, int(water.sum())
        self.dist = dist_all[water]                     # to the body's wall
        self.wall_distance = np.minimum(self.dist, np.minimum(self.x, BOX - self.x).min(1))
        self.volumes(allx, dist_all)
        self.gauss_points()
        self.extrapolation()

    @classmethod
    def at_offset(cls, n, offset=0.0):
        """The cylinder at the box's centre moved ``offset`` spacings along x and 0.613 of
        that along y."""
        h = BOX / n
        return cls(n, (BOX / 2 + offset * h, BOX / 2 + 0.613 * offset * h))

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
        correction on the cut cells (the least-squares volumes of sbp_gradient start here)."""
        h = self.h
        V = np.where(self.water, h * h, 0.0)
        cut = np.where(dist_all < h)[0]
        s = (np.arange(10) + 0.5) / 10 - 0.5
        sub = np.stack(np.meshgrid(s, s, indexing="ij"), -1).reshape(-1, 2) * h
        V[cut] = (~self.inside(allx[cut, None, :] + sub[None])).mean(1) * h * h
        vol = V[self.water].copy()
        for c in np.where(~self.water & (V > 0))[0]:     # a dry node's water to its nearest
            vol[np.argmin(np.linalg.norm(self.x - allx[c], axis=1))] += V[c]
        # exact moments of the polygonal water: box minus polygon
        a, b = self.poly, self.ends
        cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
        signed = 0.5 * cross.sum()
        cx = ((a[:, 0] + b[:, 0]) * cross).sum() / (6 * signed)
        cy = ((a[:, 1] + b[:, 1]) * cross).sum() / (6 * signed)
        area = abs(signed)
        target = np.array([BOX ** 2 - area, BOX ** 3 / 2 - area * cx, BOX ** 3 / 2 - area * cy])
        near = np.where(self.dist < h)[0]
        scale = np.sqrt(area)
        basis = np.stack([np.ones(len(near)), (self.x[near, 0] - cx) / scale,
                          (self.x[near, 1] - cy) / scale], 1) * vol[near, None]
        moments = np.stack([np.ones(self.N), self.x[:, 0], self.x[:, 1]], 1)
        alpha = np.linalg.solve(moments[near].T @ basis, target - moments.T @ vol)
        vol[near] += basis @ alpha
        self.water_volume = vol        # sbp_gradient's start; self.V its least-squares volumes
        self.V = vol.copy()
        assert vol.min() > 0, "a node's volume came out negative"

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

    def extrapolation(self, radii=(3.0, 4.0, 5.0)):
        """E (Q x N): each Gauss point's value from the quadratic weighted least-squares fit
        through the visible water nodes within radii[0] h (the next radius where those nodes
        do not determine a quadratic: two rows of nodes only, say)."""
        h, n = self.h, self.n
        base = np.floor(self.q / h - 0.5).astype(int)
        k = np.arange(-5, 7)
        cand = base[:, None, None, :] + np.stack(np.meshgrid(k, k, indexing="ij"), -1)[None]
        cand = cand.reshape(len(self.q), -1, 2)
        ok = (cand >= 0).all(-1) & (cand < n).all(-1)
        flat = np.where(ok, cand[..., 1] * n + cand[..., 0], 0)
        node = np.where(ok, self.index[flat], -1)
        xj = self.x[np.maximum(node, 0)]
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


def pairs(g: Lattice, re=2.1, reach=2.1):
    """The uncut pairs (i, j) of water nodes closer than max(re, reach) h, each once, with their
    offsets x_j - x_i (sbp_gradient keeps those beyond re h beside the body only); and, within
    re h, the box's mirror ghosts (i, the real node a ghost copies, offset): the box's
    walls fold the lattice as the code's ghosts do (P even across them)."""
    I, J, Gi, Gj, Go = [], [], [], [], []
    n = g.n
    for dx in range(-3, 4):
        for dy in range(-3, 4):
            if (dx, dy) == (0, 0) or dx * dx + dy * dy >= max(re, reach) ** 2:
                continue
            tgt = g.lattice + [dx, dy]
            inside = (tgt >= 0).all(1) & (tgt < n).all(1)
            mirror = np.where(tgt < 0, -1 - tgt, np.where(tgt >= n, 2 * n - 1 - tgt, tgt))
            j = g.index[mirror[:, 1] * n + mirror[:, 0]]
            if (dx, dy) > (0, 0):
                i = np.where(inside & (j >= 0))[0]
                vis = g.visible(g.x[i], g.x[j[i]])
                I.append(i[vis])
                J.append(j[i][vis])
            if dx * dx + dy * dy >= re * re:
                continue
            i = np.where(~inside)[0]
            Gi.append(i)
            Gj.append(j[i])
            Go.append(np.tile([dx * g.h, dy * g.h], (len(i), 1)))
    I, J = np.concatenate(I), np.concatenate(J)
    ghosts = np.concatenate(Gi), np.concatenate(Gj), np.vstack(Go)
    return I, J, g.x[J] - g.x[I], ghosts


def pair_matrix(C_i, C_j, values_i, values_j, slot, shape):
    """Rows 3 slot + m of the constraints, a column per pair: values_i at its first node's rows,
    values_j at its second's."""
    k = np.arange(len(C_i))
    return sp.csr_matrix((np.concatenate([values_i, values_j]).ravel(),
                          (np.concatenate([3 * slot[C_i][:, None] + np.arange(3),
                                           3 * slot[C_j][:, None] + np.arange(3)]).ravel(),
                           np.repeat(np.concatenate([k, k]), 3))), shape=shape)


def sbp_gradient(g: Lattice, re=2.1, band=4.0, mu=0.1, nu=1.0, reach=3.1, min_volume=0.2):
    """Q_x, Q_y and the volumes V with Q + Q^T = E^T W N E beside the body and
    Q {1, x, y} = V {0, e} at every node within ``band`` h of it (the box's walls are mirror
    folds, as in the code); of those, the one closest to exact on quadratics (the rows' second
    moments in the V^-1 norm), plus mu times the pair weights' change (weighted by 1 / w) and
    nu times the volumes' change from the cells' water fractions (in h^2); a volume that comes
    out below ``min_volume`` times its cell's water is held near 1.5 times that and the
    problem solved again."""
    I, J, r, (gi, gj, go) = pairs(g, re, reach)
    h = g.h
    d = np.linalg.norm(r, axis=1)
    w = eq2(d, re * h)                              # zero for pairs beyond r_e
    w_free = eq2(d, reach * h)
    n0 = eq2(np.linalg.norm([[1, 0], [1, 1], [2, 0]], axis=1), re).dot([4, 4, 4])
    xi = (g.x - g.centre) / h                       # coordinates in spacings
    X = np.stack([np.ones(g.N), xi[:, 0], xi[:, 1]], 1)
    near = g.dist < band * h
    free = near[I] & near[J]
    if reach > re:                                  # the farther pairs only beside the body
        keep = free | (d < re * h)
        I, J, r, d, w, w_free, free = (v[keep] for v in (I, J, r, d, w, w_free, free))
    rows_c = np.where(near)[0]
    nb = len(rows_c)
    slot = -np.ones(g.N, int)
    slot[rows_c] = np.arange(nb)
    fi, fj = I[free], J[free]
    nf, shape = len(fi), (3 * nb, len(fi))
    rho = r[free] / h
    m2 = np.stack([rho[:, 0] ** 2, rho[:, 0] * rho[:, 1], rho[:, 1] ** 2], 1)
    C = pair_matrix(fi, fj, X[fj], -X[fi], slot, shape)
    C2 = pair_matrix(fi, fj, m2, -m2, slot, shape)
    v0 = g.water_volume[rows_c] / (h * h)
    w2 = sp.diags(np.repeat(1 / v0, 3))
    H1 = (C2.T @ w2 @ C2 + mu * sp.diags(1 / w_free[free]))
    # unknowns [delta_x, delta_y, v]; constraints C delta_a - v e_a = b_a
    ev = [sp.csr_matrix((-np.ones(nb), (3 * np.arange(nb) + 1 + a, np.arange(nb))),
                        shape=(3 * nb, nb)) for a in range(2)]
    nu_v, floor = np.full(nb, nu), v0.copy()
    Cfull = sp.bmat([[C, None, ev[0]], [None, C, ev[1]]])
    dg = np.linalg.norm(go, axis=1)
    sq = np.stack([xi[:, 0] ** 2, xi[:, 0] * xi[:, 1], xi[:, 1] ** 2], 1)

    def moment_of(Q):
        """The rows' second moments about their own node, sum_j Q_ij (xi_j - xi_i)^2 etc."""
        q1, qx = Q @ np.ones(g.N), Q @ xi
        return (Q @ sq - np.stack([2 * xi[:, 0] * qx[:, 0], xi[:, 0] * qx[:, 1]
                                   + xi[:, 1] * qx[:, 0], 2 * xi[:, 1] * qx[:, 1]], 1)
                + sq * q1[:, None])[rows_c].ravel()

    def assemble(s, a):
        """Q_a in units of h from the pair weights s (S_ij = s, S_ji = -s), the box's mirror
        ghosts and the wall's term B / 2."""
        ghost = 2 * h * eq2(dg, re * h) * go[:, a] / (n0 * dg * dg)
        return sp.csr_matrix((np.concatenate([s, -s, ghost]),
                              (np.concatenate([I, J, gi]), np.concatenate([J, I, gj]))),
                             shape=(g.N, g.N)) + 0.5 * (g.E.T @ sp.diags(g.w * g.nq[:, a])
                                                        @ g.E) / h

    base, grad_rhs, b = [], [], []
    for a in range(2):
        s0 = 2 * h * w * r[:, a] / (n0 * d * d)      # eq. 4's pair weight; Q in units of h
        fixed = assemble(np.where(free, 0.0, s0), a)
        base.append(s0)
        b.append(-(fixed @ X)[rows_c].ravel())
        grad_rhs.append(-(C2.T @ (w2 @ moment_of(fixed))) + mu * s0[free] / w_free[free])
    eps = 1e-12
    for _ in range(6):     # volumes pulled up to a floor where the least squares drove them low
        Hfull = sp.block_diag([H1, H1, sp.diags(nu_v)])
        kkt = sp.bmat([[Hfull, Cfull.T], [Cfull, -eps * sp.identity(6 * nb)]], format="csc")
        lu = spl.splu(kkt)
        rhs = np.concatenate(grad_rhs + [nu_v * floor] + b)
        sol = np.zeros_like(rhs)
        n_un = 2 * nf + nb
        for _ in range(10):
            sol += lu.solve(rhs - kkt @ sol - np.concatenate([np.zeros(n_un), eps * sol[n_un:]]))
        low = sol[2 * nf:n_un] < min_volume * v0
        if not low.any():
            break
        nu_v[low], floor[low] = 1e4, min_volume * v0[low] * 1.5
    info = dict(residual=float(np.abs(Cfull @ sol[:n_un] - np.concatenate(b)).max()),
                pairs=(I, J, r, w), ghosts=(gi, gj, go))
    V = g.water_volume.copy()
    V[rows_c] = sol[2 * nf:n_un] * h * h
    info["smallest_volume"] = float(V.min() / (h * h))
    out = []
    for a in range(2):
        s = np.where(free, 0.0, base[a])
        s[free] = sol[a * nf:(a + 1) * nf]
        info[f"largest_weight_{a}"] = float(np.abs(s).max() / np.abs(base[a]).max())
        out.append((assemble(s, a) * h).tocsr())
    g.V = V
    return out[0], out[1], info


class Projection:
    """G, D, K and the solve for one lattice."""

    def __init__(self, g: Lattice, stab=1.0, reach=5.0, interior="wide", blend=(5.0, 7.0),
                 mu=0.1):
        """interior = "wide": K = D G everywhere plus ``stab`` times the checkerboard penalty on
        the pairs farther than ``reach`` h from every wall. interior = "compact": K = Q^T
        diag(chi / V) Q + sum over pairs of (1 - chi_ij) c_ij (e_i - e_j)(e_i - e_j)^T, eq. 9's
        compact lattice Laplacian (c_ij = 4 h^2 w / (lambda n0)) where chi = 0, chi = 1 within
        blend[0] h of the cylinder, 0 beyond blend[1] h, linear between; both symmetric, and
        K = D G on the rows within 2 h of the wall. ``mu``: sbp_gradient's."""
        self.g = g
        start = time.perf_counter()
        self.Qx, self.Qy, self.info = sbp_gradient(g, mu=mu)
        self.seconds = {"weights": time.perf_counter() - start}
        iv = sp.diags(1 / g.V)
        self.Gx, self.Gy = (iv @ self.Qx).tocsr(), (iv @ self.Qy).tocsr()
        A = self.Qx.T @ iv @ self.Qx + self.Qy.T @ iv @ self.Qy
        I, J, r, w = self.info["pairs"]
        if interior == "compact":
            dist = g.dist
            chi = np.clip((blend[1] * g.h - dist) / ((blend[1] - blend[0]) * g.h), 0.0, 1.0)
            gi, gj, go = self.info["ghosts"]
            re = 2.1
            close = np.linalg.norm(r, axis=1) < re * g.h
            ri = np.concatenate([I[close], J[close], gi])
            rj = np.concatenate([J[close], I[close], gj])
            dr = np.concatenate([np.linalg.norm(r[close], axis=1)] * 2
                                + [np.linalg.norm(go, axis=1)])
            wl = eq2(dr, re * g.h)
            offs = np.array([[1, 0], [1, 1], [2, 0]])
            n0 = eq2(np.linalg.norm(offs, axis=1), re) @ [4, 4, 4]
            lam = (eq2(np.linalg.norm(offs, axis=1), re) * (offs ** 2).sum(1)) @ [4, 4, 4] / n0
            c = 4 * wl / (lam * n0) * (1 - 0.5 * (chi[ri] + chi[rj]))
            c[ri == rj] = 0.0
            Lc = sp.csr_matrix((np.concatenate([c, -c]), (np.concatenate([ri, ri]),
                                                         np.concatenate([ri, rj]))),
                               shape=(g.N, g.N))
            self.K = (self.Qx.T @ sp.diags(chi / g.V) @ self.Qx
                      + self.Qy.T @ sp.diags(chi / g.V) @ self.Qy + Lc).tocsc()
        else:
            far = (g.wall_distance[I] > reach * g.h) & (g.wall_distance[J] > reach * g.h)
            I, J, r, w = I[far], J[far], r[far], w[far]
            m = len(I)
            jump = sp.csr_matrix((np.concatenate([-np.ones(m), np.ones(m)]),
                                  (np.tile(np.arange(m), 2), np.concatenate([I, J]))),
                                 shape=(m, g.N))
            half = sp.csr_matrix((np.ones(2 * m) * 0.5, (np.tile(np.arange(m), 2),
                                                          np.concatenate([I, J]))),
                                 shape=(m, g.N))
            Rm = jump - sp.diags(r[:, 0]) @ half @ self.Gx - sp.diags(r[:, 1]) @ half @ self.Gy
            self.K = (A + stab * Rm.T @ sp.diags(w / w.sum() * g.N) @ Rm).tocsc()
        self.A = A.tocsc()
        pinned = self.K.tolil()          # K's null space is the constants: pin node 0
        pinned[0, :] = 0
        pinned[0, 0] = 1.0
        pinned = pinned.tocsc()
        start = time.perf_counter()
        self.lu = umfpack.splu(pinned)
        self.seconds["factor"] = time.perf_counter() - start

    def div_h(self, u):
        """The homogeneous part V D u = -(Q_x^T u_x + Q_y^T u_y)."""
        return -(self.Qx.T @ u[:, 0] + self.Qy.T @ u[:, 1])

    def wall_flux(self, u_wall):
        """The data part V D u: E^T W (n . u_wall)."""
        return self.g.E.T @ (self.g.w * (self.g.nq * u_wall).sum(1))

    def solve(self, rhs):
        b = rhs.copy()
        b[0] = 0.0
        phi = self.lu.solve(b)
        return phi - (self.g.V @ phi) / self.g.V.sum()

    def project(self, u, u_wall):
        phi = self.solve(-(self.div_h(u) + self.wall_flux(u_wall)))
        return u - np.stack([self.Gx @ phi, self.Gy @ phi], 1), phi


def field_errors(g: Lattice, P: Projection):
    """G, D and D G (with the exact Neumann data) on smooth fields at the nodes within 1 h and
    1-3 h of the cylinder, relative to the field's largest gradient, divergence, Laplacian."""
    k = 2 * np.pi / 0.08

    def p_of(z):
        return np.sin(k * z[..., 0] + 0.3) * np.cos(0.7 * k * z[..., 1] - 0.2)

    def grad_p(z):
        a, b = k * z[..., 0] + 0.3, 0.7 * k * z[..., 1] - 0.2
        return np.stack([k * np.cos(a) * np.cos(b), -0.7 * k * np.sin(a) * np.sin(b)], -1)

    def u_of(z):
        return np.stack([np.sin(k * z[..., 0]) * np.cos(0.8 * k * z[..., 1]),
                         np.cos(0.6 * k * z[..., 0] + 0.1) * np.sin(k * z[..., 1])], -1)

    def div_of(z):
        return (k * np.cos(k * z[..., 0]) * np.cos(0.8 * k * z[..., 1])
                + k * np.cos(0.6 * k * z[..., 0] + 0.1) * np.cos(k * z[..., 1]))

    x = g.x
    p = p_of(x)
    gp = np.stack([P.Gx @ p, P.Gy @ p], 1)
    du = (P.div_h(u_of(x)) + P.wall_flux(u_of(g.q))) / g.V
    lap = -1.49 * k * k * p
    Lp = -(P.A @ p - P.wall_flux(grad_p(g.q))) / g.V        # D G p with the exact Neumann data
    dist = g.dist
    scale_g = np.linalg.norm(grad_p(x), axis=1).max()    # as tools/near_wall_fit.py's
    scale_d, scale_l = np.abs(div_of(x)).max(), np.abs(lap).max()
    out = {}
    for lo, hi in ((0, 1), (1, 3)):
        m = (dist >= lo * g.h) & (dist < hi * g.h)
        out[f"gradient {lo}-{hi} h"] = np.linalg.norm(gp - grad_p(x), axis=1)[m].max() / scale_g
        out[f"divergence {lo}-{hi} h"] = np.abs(du - div_of(x))[m].max() / scale_d
        out[f"D G Laplacian {lo}-{hi} h"] = np.abs(Lp - lap)[m].max() / scale_l
    return out


def manufactured(g: Lattice, P: Projection):
    """The projection of a gradient field u* = grad p beside the cylinder at rest: exactly,
    phi = p and u** = 0. p = cos(5 pi x / L) cos(4 pi y / L) - 1.7 cos(3 pi x / L)
    cos(6 pi y / L) (dP/dn = 0 on the box's walls, as its folds impose). Errors within 3 h of
    the cylinder and everywhere, relative to max |p| and max |grad p|."""
    modes = ((5, 4), (3, 6))

    def parts(z):
        out = []
        for mx, my in modes:
            ax, ay = mx * np.pi / BOX, my * np.pi / BOX
            cx, cy = np.cos(ax * z[:, 0]), np.cos(ay * z[:, 1])
            sx, sy = np.sin(ax * z[:, 0]), np.sin(ay * z[:, 1])
            out.append((cx * cy, np.stack([-ax * sx * cy, -ay * cx * sy], 1)))
        return out

    c = -1.7

    def field(z):
        (p1, g1), (p2, g2) = parts(z)
        return p1 + c * p2, g1 + c * g2

    p, grad = field(g.x)
    u, phi = P.project(grad, np.zeros_like(g.q))
    p = p - (g.V @ p) / g.V.sum()
    dist = g.dist
    m = dist < 3 * g.h
    scale_p, scale_g = np.abs(p).max(), np.linalg.norm(grad, axis=1).max()
    return {"pressure 0-3 h": np.abs(phi - p)[m].max() / scale_p,
            "pressure all": np.abs(phi - p).max() / scale_p,
            "velocity 0-3 h": np.linalg.norm(u, axis=1)[m].max() / scale_g,
            "velocity all": np.linalg.norm(u, axis=1).max() / scale_g}


def gain(g: Lattice, P: Projection, iterations=200):
    """The projection's largest gain in the V-norm (power iteration), and the largest
    divergence left at the nodes within 2 h of the cylinder by projecting a random field."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal((g.N, 2))
    sq = np.sqrt(g.V)[:, None]
    zero = np.zeros_like(g.q)
    largest = 0.0
    for _ in range(iterations):
        u = u / np.linalg.norm(u * sq)
        v, _ = P.project(u, zero)
        largest = np.linalg.norm(v * sq)
        u = v
    v, _ = P.project(rng.standard_normal((g.N, 2)), zero)
    dist = g.dist
    div = (P.div_h(v) / g.V)
    return largest, float(np.abs(div[dist < 2 * g.h]).max() * g.h), float(np.abs(div).max() * g.h)


def added_mass(g: Lattice, P: Projection):
    d = P.wall_flux(np.tile([0.0, 1.0], (len(g.q), 1)))
    phi = P.solve(-d)
    m_a = -RHO * (g.w * g.nq[:, 1] * (g.E @ phi)).sum()
    box = potential.polygon_box((0, 0), (BOX, BOX), 256)
    reference = potential.added_mass(g.poly[::max(1, len(g.poly) // 512)], box, RHO)
    return m_a / reference - 1.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("check", "added-mass", "cost"))
    ap.add_argument("--grids", default="50,100,200")
    ap.add_argument("--offset", type=float, default=0.0)
    ap.add_argument("--stab", type=float, default=1.0)
    ap.add_argument("--interior", choices=("wide", "compact"), default="wide",
                    help="K away from the wall: D G with a checkerboard penalty, or eq. 9's")
    a = ap.parse_args(argv)
    if a.what == "cost":
        print("| nodes | per D | K entries a row: wide, compact, eq. 9's everywhere | UMFPACK "
              "factor [s]: the same | the weights' least squares [s] |")
        print("| --- | --- | --- | --- | --- |")
        for n in (int(s) for s in a.grids.split(",")):
            g = Lattice.at_offset(n, a.offset)
            runs = [Projection(g, interior="wide"), Projection(g, interior="compact"),
                    Projection(g, interior="compact", blend=(-2.0, -1.0))]
            print(f"| {n} x {n} | {2 * g.radius / g.h:g} | "
                  + ", ".join(f"{P.K.nnz / g.N:.1f}" for P in runs) + " | "
                  + ", ".join(f"{P.seconds['factor']:.3f}" for P in runs)
                  + f" | {runs[0].seconds['weights']:.2f} |", flush=True)
        return 0
    for n in (int(s) for s in a.grids.split(",")):
        g = Lattice.at_offset(n, a.offset)
        P = Projection(g, a.stab, interior=a.interior)
        row = {"per D": 2 * g.radius / g.h, "SBP residual": P.info["residual"],
               "largest weight": P.info["largest_weight_0"],
               "smallest V": P.info["smallest_volume"], "K entries a row": P.K.nnz / g.N}
        if a.what == "check":
            row.update(field_errors(g, P))
            row.update(manufactured(g, P))
            row["gain"], row["div 2h (h/U)"], row["div all"] = gain(g, P)
        else:
            row["added mass"] = added_mass(g, P)
        print(" | ".join(f"{k} {v:.6g}" for k, v in row.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
