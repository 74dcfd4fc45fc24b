"""The projection beside the body with the summation-by-parts gradient G = V^-1 Q
(jellywarp.sbp.gradient) and its adjoint divergence

    V D u = -(Q_x^T u_x + Q_y^T u_y) + E^T W (n . u_wall),

exact on linear fields (V G . u plus a penalty on the extrapolated normal velocity's mismatch
E u - u_wall). Pressure: K phi = -(V D u*), u** = u* - G phi, phi = dt p / rho, with K
symmetric, K >= D G's part and K = D G on the rows within 2 h of the wall, so that the
projection's gain is at most 1 in the water's energy and D u** = 0 there exactly. Away from the
wall (``interior``): "compact", D G blended into eq. 9's compact lattice Laplacian (chi = 1
within blend[0] h of the body, 0 beyond blend[1] h; 15-23 entries a row), or "wide", D G plus a
penalty on the collocated lattice's checkerboard beyond 5 h of every wall (70-odd a row)."""

import time

import numpy as np
import scipy.sparse as sp

from jellywarp.sbp.gradient import factor, sbp_gradient
from jellywarp.sbp.lattice import Lattice, eq2, lattice_n0_lambda

INTERIORS = ("compact", "wide")


def compact_laplacian(g: Lattice, I, J, r, ghosts, chi, re=2.1):
    """Eq. 9's compact lattice Laplacian weighted by 1 - chi: sum over the pairs within re h
    (and the walls' mirror ghosts) of c_ij (1 - chi_ij) (e_i - e_j)(e_i - e_j)^T, c_ij =
    4 h^2 w / (lambda n0), lambda the lattice's."""
    gi, gj, go = ghosts
    close = np.linalg.norm(r, axis=1) < re * g.h
    ri = np.concatenate([I[close], J[close], gi])
    rj = np.concatenate([J[close], I[close], gj])
    dr = np.concatenate([np.linalg.norm(r[close], axis=1)] * 2 + [np.linalg.norm(go, axis=1)])
    n0, lam = lattice_n0_lambda(re)
    c = 4 * eq2(dr, re * g.h) / (lam * n0) * (1 - 0.5 * (chi[ri] + chi[rj]))
    c[ri == rj] = 0.0
    return sp.csr_matrix((np.concatenate([c, -c]), (np.concatenate([ri, ri]),
                                                   np.concatenate([ri, rj]))),
                         shape=(g.N, g.N))


class Projection:
    """G, D, K and the solve for one lattice (``mu``: sbp_gradient's)."""

    def __init__(self, g: Lattice, interior="compact", mu=0.1, stab=1.0, reach=5.0,
                 blend=(5.0, 7.0)):
        if interior not in INTERIORS:
            raise ValueError(f"interior must be one of {INTERIORS}, not {interior!r}")
        self.g = g
        start = time.perf_counter()
        self.Qx, self.Qy, self.info = sbp_gradient(g, mu=mu)
        self.seconds = {"weights": time.perf_counter() - start}
        iv = sp.diags(1 / g.V)
        self.Gx, self.Gy = (iv @ self.Qx).tocsr(), (iv @ self.Qy).tocsr()
        I, J, r, w = self.info["pairs"]
        if interior == "compact":
            chi = np.clip((blend[1] * g.h - g.dist) / ((blend[1] - blend[0]) * g.h), 0.0, 1.0)
            self.K = (self.Qx.T @ sp.diags(chi / g.V) @ self.Qx
                      + self.Qy.T @ sp.diags(chi / g.V) @ self.Qy
                      + compact_laplacian(g, I, J, r, self.info["ghosts"], chi)).tocsc()
        else:
            far = (g.wall_distance[I] > reach * g.h) & (g.wall_distance[J] > reach * g.h)
            I, J, r, w = I[far], J[far], r[far], w[far]
            m = len(I)
            rows = np.tile(np.arange(m), 2)
            jump = sp.csr_matrix((np.r_[-np.ones(m), np.ones(m)], (rows, np.r_[I, J])),
                                 shape=(m, g.N))
            half = sp.csr_matrix((np.full(2 * m, 0.5), (rows, np.r_[I, J])), shape=(m, g.N))
            Rm = jump - sp.diags(r[:, 0]) @ half @ self.Gx - sp.diags(r[:, 1]) @ half @ self.Gy
            self.K = (self.laplacian() + stab * Rm.T @ sp.diags(w / w.sum() * g.N) @ Rm).tocsc()
        # K's null space is the constants: pin node 0 (its row the identity's)
        keep = np.ones(g.N)
        keep[0] = 0.0
        pinned = (sp.diags(keep) @ self.K + sp.csr_matrix(([1.0], ([0], [0])), shape=self.K.shape))
        pinned.eliminate_zeros()
        start = time.perf_counter()
        self.lu = factor(pinned.tocsc())
        self.seconds["factor"] = time.perf_counter() - start

    def laplacian(self):
        """D G's homogeneous part, Q_x^T V^-1 Q_x + Q_y^T V^-1 Q_y."""
        iv = sp.diags(1 / self.g.V)
        return (self.Qx.T @ iv @ self.Qx + self.Qy.T @ iv @ self.Qy).tocsc()

    def div_h(self, u):
        """The homogeneous part V D u = -(Q_x^T u_x + Q_y^T u_y)."""
        return -(self.Qx.T @ u[:, 0] + self.Qy.T @ u[:, 1])

    def wall_flux(self, u_wall):
        """The data part V D u: E^T W (n . u_wall)."""
        return self.g.E.T @ (self.g.w * (self.g.nq * u_wall).sum(1))

    def gradient(self, phi):
        return np.stack([self.Gx @ phi, self.Gy @ phi], 1)

    def solve(self, rhs):
        """K phi = rhs, phi of zero V-weighted mean."""
        b = rhs.copy()
        b[0] = 0.0
        phi = self.lu.solve(b)
        return phi - (self.g.V @ phi) / self.g.V.sum()

    def project(self, u, u_wall):
        """u** and phi for the field u and the wall's velocity at the Gauss points."""
        phi = self.solve(-(self.div_h(u) + self.wall_flux(u_wall)))
        return u - self.gradient(phi), phi
