"""Analytic solutions and reference data for the validation scenes (docs/design.md): a scene's
keys in, arrays out; the scene's checks read the tables here, so this module imports no scene at
run time."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:   # annotations only: jellywarp.scene.checks imports this module
    from jellywarp.scene import Scene


def taylor_green_decay_rate(scene: Scene, viscosity: float | None = None) -> float:
    """Velocity amplitude decay rate [1/s] of the standard mode: 2 nu k^2 (8 pi^2 nu on a unit
    box), for the scene's viscosity or the one given."""
    lx, ly = scene.domain.size
    kx, ky = 2 * np.pi / lx, 2 * np.pi / ly
    nu = scene.fluid.viscosity if viscosity is None else viscosity
    return nu * (kx**2 + ky**2)


def taylor_green_velocity(x: np.ndarray, t: float, scene: Scene) -> np.ndarray:
    """u = U sin(kx) cos(ky) e^(-rate t), v = -U (kx/ky) cos(kx) sin(ky) e^(-rate t); (N, 2) [m/s]."""
    lx, ly = scene.domain.size
    ox, oy = scene.domain.origin
    kx, ky = 2 * np.pi / lx, 2 * np.pi / ly
    a = scene.initial.amplitude * np.exp(-taylor_green_decay_rate(scene) * t)
    px, py = kx * (x[:, 0] - ox), ky * (x[:, 1] - oy)
    return np.stack([a * np.sin(px) * np.cos(py), -a * (kx / ky) * np.cos(px) * np.sin(py)], axis=1)


def poiseuille_velocity(x: np.ndarray, scene: Scene) -> np.ndarray:
    """Steady plane Poiseuille flow driven by the body force between the two walls; (N, 2) [m/s].

    With walls normal to axis a (the non-periodic one) a distance H apart and force f along the
    other axis: u(s) = f s (H - s) / (2 nu), s the distance from a wall.
    """
    d = scene.domain
    if d.periodic[0] == d.periodic[1]:
        raise ValueError("Poiseuille flow needs exactly one periodic axis")
    a = 0 if not d.periodic[0] else 1
    b = 1 - a
    s = x[:, a] - d.origin[a]
    f = scene.fluid.body_force[b]
    u = np.zeros_like(x)
    u[:, b] = f * s * (d.size[a] - s) / (2.0 * scene.fluid.viscosity)
    return u


# Ghia, Ghia & Shin (1982), J. Comput. Phys. 48:387-411, Tables I and II: lid-driven cavity,
# u along the vertical centreline x = 0.5 and v along the horizontal centreline y = 0.5, in
# units of the lid speed, on a unit box with the lid at y = 1 moving in +x.
GHIA_Y = np.array([1.0000, 0.9766, 0.9688, 0.9609, 0.9531, 0.8516, 0.7344, 0.6172, 0.5000,
                   0.4531, 0.2813, 0.1719, 0.1016, 0.0703, 0.0625, 0.0547, 0.0000])
GHIA_U = {
    100: np.array([1.00000, 0.84123, 0.78871, 0.73722, 0.68717, 0.23151, 0.00332, -0.13641,
                   -0.20581, -0.21090, -0.15662, -0.10150, -0.06434, -0.04775, -0.04192,
                   -0.03717, 0.00000]),
    400: np.array([1.00000, 0.75837, 0.68439, 0.61756, 0.55892, 0.29093, 0.16256, 0.02135,
                   -0.11477, -0.17119, -0.32726, -0.24299, -0.14612, -0.10338, -0.09266,
                   -0.08186, 0.00000]),
    1000: np.array([1.00000, 0.65928, 0.57492, 0.51117, 0.46604, 0.33304, 0.18719, 0.05702,
                    -0.06080, -0.10648, -0.27805, -0.38289, -0.29730, -0.22220, -0.20196,
                    -0.18109, 0.00000]),
}
# Re = 400, v at x = 0.9063 is tabulated as -0.23827 between -0.22847 and -0.44993: widely
# taken as a misprint in the table (other solvers give about -0.38 there). It is kept as printed
# and reported, with the worst deviation over the other points given beside it.
GHIA_SUSPECT_V = {400: 5}
GHIA_X = np.array([1.0000, 0.9688, 0.9609, 0.9531, 0.9453, 0.9063, 0.8594, 0.8047, 0.5000,
                   0.2344, 0.2266, 0.1563, 0.0938, 0.0781, 0.0703, 0.0625, 0.0000])
GHIA_V = {
    100: np.array([0.00000, -0.05906, -0.07391, -0.08864, -0.10313, -0.16914, -0.22445,
                   -0.24533, 0.05454, 0.17527, 0.17507, 0.16077, 0.12317, 0.10890, 0.10091,
                   0.09233, 0.00000]),
    400: np.array([0.00000, -0.12146, -0.15663, -0.19254, -0.22847, -0.23827, -0.44993,
                   -0.38598, 0.05186, 0.30174, 0.30203, 0.28124, 0.22965, 0.20920, 0.19713,
                   0.18360, 0.00000]),
    1000: np.array([0.00000, -0.21388, -0.27669, -0.33714, -0.39188, -0.51550, -0.42665,
                    -0.31966, 0.02526, 0.32235, 0.33075, 0.37095, 0.32627, 0.30353, 0.29012,
                    0.27485, 0.00000]),
}


def cavity_reynolds(scene: Scene) -> int:
    """Re = U L / nu of a lid-driven cavity scene, rounded (the lid is the top wall)."""
    return round(scene.domain.top_velocity[0] * scene.domain.size[0] / scene.fluid.viscosity)


def cavity_centrelines(u: np.ndarray, nx: int, ny: int, lid: float):
    """Interpolate node velocities (N, 2) of a unit cavity onto Ghia's centreline points.

    Returns (u at GHIA_Y on x = 0.5, v at GHIA_X on y = 0.5), both divided by the lid speed.
    Walls enter as known values (u = lid at the top, 0 elsewhere), so points at y = 1 or
    x = 0 interpolate between the wall and the first node.
    """
    from scipy.interpolate import RegularGridInterpolator   # heavy: scipy, off the scene import

    ux = u[:, 0].reshape(ny, nx) / lid
    vy = u[:, 1].reshape(ny, nx) / lid
    xs = np.concatenate([[0.0], (np.arange(nx) + 0.5) / nx, [1.0]])
    ys = np.concatenate([[0.0], (np.arange(ny) + 0.5) / ny, [1.0]])

    def padded(f, top):
        g = np.zeros((ny + 2, nx + 2))
        g[1:-1, 1:-1] = f
        g[-1, :] = top
        return g

    fu = RegularGridInterpolator((ys, xs), padded(ux, 1.0))
    fv = RegularGridInterpolator((ys, xs), padded(vy, 0.0))
    u_line = fu(np.stack([GHIA_Y, np.full_like(GHIA_Y, 0.5)], axis=1))
    v_line = fv(np.stack([np.full_like(GHIA_X, 0.5), GHIA_X], axis=1))
    return u_line, v_line
