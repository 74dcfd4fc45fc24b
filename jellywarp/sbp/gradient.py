"""The summation-by-parts gradient's pair weights and the nodes' volumes: G = V^-1 Q with

    Q = S + B / 2,   B = E^T W N E,

S antisymmetric on the pairs the body does not cut: eq. 4's pair weights (2 h^2 w(r) r /
(n0 r^2), r_e = 2.1 h) away from the body; within ``band`` h of it, pairs out to ``reach`` h
whose weights and the nodes' volumes V come from one least-squares problem (a KKT system):
G exact on 1, x and y at every node there (equality constraints), as close to exact on
quadratics as the pairs allow (the rows' second moments in the V^-1 norm), plus ``mu`` times
the weights' change (by 1 / w) and ``nu`` times the volumes' change from the cells' water
fractions. The box's walls fold the lattice as the code's ghosts do (P even across them); a
periodic side wraps it."""

import warnings

import numpy as np
import scikits.umfpack as umfpack
import scipy.sparse as sp

from jellywarp.sbp.lattice import Lattice, eq2, lattice_n0_lambda


def pairs(g: Lattice, re=2.1, reach=2.1):
    """The uncut pairs (i, j) of water nodes closer than max(re, reach) h, each once, with their
    offsets x_j - x_i (across a periodic side too); and, within re h, the walls' mirror ghosts
    (i, the real node a ghost copies, offset)."""
    I, J, R, Gi, Gj, Go = [], [], [], [], [], []
    nx, ny = g.shape
    for dx in range(-3, 4):
        for dy in range(-3, 4):
            if (dx, dy) == (0, 0) or dx * dx + dy * dy >= max(re, reach) ** 2:
                continue
            tgt = g.lattice + [dx, dy]
            inside = np.ones(g.N, bool)
            mirror = tgt.copy()
            for a, n in enumerate((nx, ny)):
                if g.periodic[a]:
                    mirror[:, a] %= n
                else:
                    inside &= (tgt[:, a] >= 0) & (tgt[:, a] < n)
                    mirror[:, a] = np.where(tgt[:, a] < 0, -1 - tgt[:, a],
                                            np.where(tgt[:, a] >= n, 2 * n - 1 - tgt[:, a],
                                                     tgt[:, a]))
            j = g.index[mirror[:, 1] * nx + mirror[:, 0]]
            offset = np.array([dx, dy], float) * g.h
            if (dx, dy) > (0, 0):
                i = np.where(inside & (j >= 0))[0]
                vis = np.ones(len(i), bool)     # a pair shorter than i's distance: uncut
                close = g.dist[i] <= np.hypot(dx, dy) * g.h
                vis[close] = g.visible(g.x[i[close]], g.x[i[close]] + offset)
                I.append(i[vis])
                J.append(j[i][vis])
                R.append(np.tile(offset, (int(vis.sum()), 1)))
            if dx * dx + dy * dy >= re * re:
                continue
            i = np.where(~inside)[0]
            Gi.append(i)
            Gj.append(j[i])
            Go.append(np.tile(offset, (len(i), 1)))
    ghosts = np.concatenate(Gi), np.concatenate(Gj), np.vstack(Go)
    return np.concatenate(I), np.concatenate(J), np.vstack(R), ghosts


def pair_matrix(C_i, C_j, values_i, values_j, slot, shape):
    """Rows 3 slot + m of the constraints, a column per pair: values_i at its first node's rows,
    values_j at its second's."""
    k = np.arange(len(C_i))
    return sp.csr_matrix((np.concatenate([values_i, values_j]).ravel(),
                          (np.concatenate([3 * slot[C_i][:, None] + np.arange(3),
                                           3 * slot[C_j][:, None] + np.arange(3)]).ravel(),
                           np.repeat(np.concatenate([k, k]), 3))), shape=shape)


def factor(A):
    """UMFPACK's LU of A (CSC), its own iterative refinement off (two steps by default, each a
    matrix product and a solve: 4 times the solve's cost here); the callers refine or check
    their residual themselves."""
    lu = umfpack.splu(A)
    lu.umf.control[umfpack.UMFPACK_IRSTEP] = 0
    return lu


def saddle_solve(Dp, A, Dd, rp, rd, eps, sweeps=20):
    """[[Dp, A^T], [A, -Dd]] [x; y] = [rp; rd] (Dp > 0 diagonal, Dd >= 0 diagonal) through the
    Schur complement S = A Dp^-1 A^T + Dd + eps (SPD; eps regularises the constraints' rows,
    where Dd is 0), factored by UMFPACK, and refined against the unregularised system until it
    stops improving: until a sweep's relative change is not below half the last one's (the
    bell's at 100 x 100 nodes: 1, 2e-5, 2e-8, 2e-11, 3e-13, then 2e-13 sweep after sweep, the
    factorization's round-off) or falls below 1e-14."""
    S = (A @ sp.diags(1 / Dp) @ A.T + sp.diags(Dd + eps)).tocsc()
    x, y = np.zeros(len(Dp)), np.zeros(A.shape[0])
    last = np.inf
    with warnings.catch_warnings():    # S is near-singular where constraints nearly repeat:
        warnings.simplefilter("ignore", umfpack.UmfpackWarning)   # the refinement answers it
        lu = factor(S)
        for _ in range(sweeps):
            ep, ed = rp - Dp * x - A.T @ y, rd - A @ x + Dd * y
            dy = lu.solve(A @ (ep / Dp) - ed)
            dx = (ep - A.T @ dy) / Dp
            x, y = x + dx, y + dy
            change = np.abs(dx).max() / max(np.abs(x).max(), 1e-300)
            if change <= 1e-14 or change > 0.5 * last:
                break
            last = change
    return x


def sbp_gradient(g: Lattice, re=2.1, band=4.0, mu=0.1, nu=1.0, reach=3.1, min_volume=0.2):
    """Q_x, Q_y (CSR, N x N) and the volumes g.V with Q + Q^T = E^T W N E beside the body and
    Q {1, x, y} = V {0, e} at every node within ``band`` h of it; of those, the one closest to
    exact on quadratics, plus mu times the pair weights' change and nu times the volumes'
    change from the cells' water fractions (in h^2). A volume that comes out below
    ``min_volume`` times its cell's water is held near 1.5 times that and the problem solved
    again."""
    I, J, r, (gi, gj, go) = pairs(g, re, reach)
    h = g.h
    d = np.linalg.norm(r, axis=1)
    w = eq2(d, re * h)                              # zero for pairs beyond r_e
    w_free = eq2(d, reach * h)
    n0, _ = lattice_n0_lambda(re)
    xi = (g.x - g.centre) / h                       # coordinates in spacings
    X = np.stack([np.ones(g.N), xi[:, 0], xi[:, 1]], 1)
    # every row the wall's term reaches is constrained (E's stencils reach 3 h, 5 h at most)
    band = max(band, float(g.dist[g.E.indices].max()) / h + 1e-9)
    near = g.dist < band * h
    side = np.minimum(g.x - g.lo, g.lo + g.size - g.x)[near]
    if len(side) and side.min() < max(re, reach) * h:
        raise ValueError(f"the body comes within {band + max(re, reach):g} spacings of the "
                         "box's side: its least-squares rows would reach past it")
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
    C = pair_matrix(fi, fj, X[fi] + np.c_[np.zeros(nf), rho], -X[fi], slot, shape)
    C2 = pair_matrix(fi, fj, m2, -m2, slot, shape)
    v0 = g.water_volume[rows_c] / (h * h)
    w_half = sp.diags(np.repeat(1 / np.sqrt(v0), 3))
    ev = [sp.csr_matrix((-np.ones(nb), (3 * np.arange(nb) + 1 + a, np.arange(nb))),
                        shape=(3 * nb, nb)) for a in range(2)]
    nu_v, floor = np.full(nb, nu), v0.copy()
    # unknowns [delta_x, delta_y, v]; constraints C delta_a + ev_a v = b_a (G exact on 1, x,
    # y) and the second moments' residuals eta_a = W^1/2 (C2 delta_a + m_a), m_a the fixed
    # pairs': the augmented least squares, whose primal block is diagonal
    Cfull = sp.bmat([[C, None, ev[0]], [None, C, ev[1]]])
    none = sp.csr_matrix((3 * nb, nb))
    moments = sp.bmat([[w_half @ C2, None, none], [None, w_half @ C2, none]])
    A = sp.bmat([[moments], [Cfull]], format="csr")
    dg = np.linalg.norm(go, axis=1)
    sq = np.stack([xi[:, 0] ** 2, xi[:, 0] * xi[:, 1], xi[:, 1] ** 2], 1)

    def moment_of(Q):
        """The rows' second moments about their own node, sum_j Q_ij (xi_j - xi_i)^2 etc."""
        q1, qx = Q @ np.ones(g.N), Q @ xi
        return (Q @ sq - np.stack([2 * xi[:, 0] * qx[:, 0], xi[:, 0] * qx[:, 1]
                                   + xi[:, 1] * qx[:, 0], 2 * xi[:, 1] * qx[:, 1]], 1)
                + sq * q1[:, None])[rows_c].ravel()

    def moments_of_ghosts(a):
        """The mirror ghosts' share of Q_a, in units of h (one-sided: the walls' fold)."""
        return 2 * h * eq2(dg, re * h) * go[:, a] / (n0 * dg * dg)

    def assemble(s, a):
        """Q_a in units of h from the pair weights s (S_ij = s, S_ji = -s), the box's mirror
        ghosts and the wall's term B / 2."""
        return sp.csr_matrix((np.concatenate([s, -s, moments_of_ghosts(a)]),
                              (np.concatenate([I, J, gi]), np.concatenate([J, I, gj]))),
                             shape=(g.N, g.N)) + 0.5 * (g.E.T @ sp.diags(g.w * g.nq[:, a])
                                                        @ g.E) / h

    base, grad_rhs, m_rhs, b = [], [], [], []
    for a in range(2):
        s0 = 2 * h * w * r[:, a] / (n0 * d * d)      # eq. 4's pair weight; Q in units of h
        fixed = assemble(np.where(free, 0.0, s0), a)
        base.append(s0)
        b.append(-(fixed @ X)[rows_c].ravel())
        grad_rhs.append(mu * s0[free] / w_free[free])
        m_rhs.append(-(w_half @ moment_of(fixed)))
    n_un = 2 * nf + nb
    dual = np.r_[np.ones(6 * nb), np.zeros(6 * nb)]
    for _ in range(6):     # volumes pulled up to a floor where the least squares drove them low
        primal = np.r_[np.tile(mu / w_free[free], 2), nu_v]
        sol = saddle_solve(primal, A, dual, np.concatenate(grad_rhs + [nu_v * floor]),
                           np.concatenate(m_rhs + b), np.r_[np.zeros(6 * nb),
                                                             np.full(6 * nb, 1e-10)])
        low = (sol[2 * nf:n_un] < min_volume * v0) & (nu_v < 1e4)
        if not low.any():
            break
        nu_v[low], floor[low] = 1e4, min_volume * v0[low] * 1.5
    info = dict(residual=float(np.abs(Cfull @ sol[:n_un] - np.concatenate(b)).max()),
                pairs=(I, J, r, w), ghosts=(gi, gj, go))
    if not info["residual"] < 1e-8:
        raise ValueError(f"the weights' least squares left the gradient inexact on linear "
                         f"fields by {info['residual']:.3g} (of 1 per spacing)")
    V = g.water_volume.copy()
    V[rows_c] = sol[2 * nf:n_un] * h * h
    info["smallest_volume"] = float(V.min() / (h * h))
    if not V.min() > 0:
        raise ValueError(f"a water node's volume came out {V.min() / (h * h):.3g} of a cell")
    out = []
    for a in range(2):
        s = np.where(free, 0.0, base[a])
        s[free] = sol[a * nf:(a + 1) * nf]
        info[f"largest_weight_{a}"] = float(np.abs(s).max() / np.abs(base[a]).max())
        out.append((assemble(s, a) * h).tocsr())
    g.V = V
    return out[0], out[1], info
