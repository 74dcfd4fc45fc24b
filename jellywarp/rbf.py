"""Thin-plate volume spline space mapping (paper sec. 3, 5 and appendix, eqs. 14-17).

In 2D the thin-plate kernel of order m = 2 is phi(r) = r^2 log r: it is the fundamental solution
of the biharmonic operator that eq. 14 minimises for m = 2 in the plane (the paper prints
r log r, which is not conditionally positive definite of order 2 in 2D). The polynomial part
has three terms, 1, x, y.

The map carries rest positions P to P + f(P), where each component of f is the volume spline
(eq. 15) that interpolates the displacements h_i = d_i - q_i at the N = 10 + k centres: 8 anchors
on a padded bounding box and 2 on the axis (h = 0), and the k control points. The bending
energy of the map is h_x^T L h_x + h_y^T L h_y with L the upper-left N x N block of T^-1
(Bookstein's bending-energy matrix; the paper's "A^-1"); it is zero for an affine map.
"""

from dataclasses import dataclass

import numpy as np


def thin_plate(r: np.ndarray) -> np.ndarray:
    """phi(r) = r^2 log r, with phi(0) = 0 [m^2]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(r > 0, r * r * np.log(np.where(r > 0, r, 1.0)), 0.0)


@dataclass
class VolumeSpline:
    """The fitted map: centres (N, 2), weights lambda (N, 2), affine coefficients v (3, 2)."""

    centres: np.ndarray
    weights: np.ndarray
    affine: np.ndarray
    bending: np.ndarray  # L, (N, N)
    heights: np.ndarray  # h, (N, 2)

    def displacement(self, p: np.ndarray) -> np.ndarray:
        """f(P), eq. 15, at points p (M, 2) [m]."""
        r = np.linalg.norm(p[:, None, :] - self.centres[None, :, :], axis=2)
        basis = np.column_stack([np.ones(len(p)), p])
        return thin_plate(r) @ self.weights + basis @ self.affine

    def __call__(self, p: np.ndarray) -> np.ndarray:
        return p + self.displacement(p)

    def bending_energy(self) -> float:
        """h_x^T L h_x + h_y^T L h_y (sec. 5), dimensionless: the thin-plate energy is
        scale-invariant in 2D."""
        h = self.heights
        return float(h[:, 0] @ self.bending @ h[:, 0] + h[:, 1] @ self.bending @ h[:, 1])


def fit_volume_spline(sources: np.ndarray, targets: np.ndarray) -> VolumeSpline:
    """Solve T x = b (eqs. 16-17) for the spline taking ``sources`` (N, 2) to ``targets``."""
    n = len(sources)
    r = np.linalg.norm(sources[:, None, :] - sources[None, :, :], axis=2)
    b = np.column_stack([np.ones(n), sources])
    t = np.zeros((n + 3, n + 3))
    t[:n, :n] = thin_plate(r)
    t[:n, n:] = b
    t[n:, :n] = b.T
    heights = targets - sources
    rhs = np.vstack([heights, np.zeros((3, 2))])
    cond = np.linalg.cond(t)
    if not np.isfinite(cond) or cond > 1e14:
        raise ValueError(f"thin-plate system is singular (condition number {cond:.3g}): two "
                         "centres coincide or all lie on a line")
    tinv = np.linalg.inv(t)
    x = tinv @ rhs
    return VolumeSpline(sources.copy(), x[:n], x[n:], tinv[:n, :n], heights)


def anchors(contour: np.ndarray, apex_outer: np.ndarray, apex_inner: np.ndarray,
            pad: float = 0.25) -> np.ndarray:
    """The 10 fixed centres: 8 on the bounding box of the contour padded by ``pad`` of its size
    on each side (so no anchor coincides with a margin control point), and the 2 apices on the
    axis, (10, 2) [m]."""
    lo, hi = contour.min(axis=0), contour.max(axis=0)
    span = hi - lo
    lo, hi = lo - pad * span, hi + pad * span
    mid = (lo + hi) / 2
    box = np.array([[lo[0], lo[1]], [mid[0], lo[1]], [hi[0], lo[1]], [hi[0], mid[1]],
                    [hi[0], hi[1]], [mid[0], hi[1]], [lo[0], hi[1]], [lo[0], mid[1]]])
    return np.vstack([box, apex_outer[None], apex_inner[None]])


def stroke_map(fixed: np.ndarray, rest_controls: np.ndarray,
               contracted_controls: np.ndarray) -> VolumeSpline:
    """The full-contraction map: fixed centres stay, control points q_i go to d_i."""
    sources = np.vstack([fixed, rest_controls])
    targets = np.vstack([fixed, contracted_controls])
    return fit_volume_spline(sources, targets)


def gait_phase(t: float, t_cont: float, t_exp: float) -> float:
    """Contraction phase s in [0, 1] at time t [s]: s = (1 - cos(pi tau / t_cont)) / 2 while
    contracting, s = (1 + cos(pi (tau - t_cont) / t_exp)) / 2 while expanding, tau = t modulo
    the cycle t_cont + t_exp. Smooth at both turning points (zero velocity)."""
    tau = t % (t_cont + t_exp)
    if tau < t_cont:
        return 0.5 * (1.0 - np.cos(np.pi * tau / t_cont))
    return 0.5 * (1.0 + np.cos(np.pi * (tau - t_cont) / t_exp))
