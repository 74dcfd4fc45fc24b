"""The summation-by-parts projection of jellywarp.sbp (method.pressure_rows = "sbp") checked on
the cut cylinder's lattice: a gradient with the summation-by-parts property and the divergence
its adjoint (issue 18, item 2). The step's cases are `jellywarp report coupling`'s _sbp ones.

    python tools/near_wall_sbp.py check --grids 50,100,200 [--offset 0.37] [--interior compact]
    python tools/near_wall_sbp.py added-mass --grids 50,100,200,400 [--offset 0.37] [...]

The cylinder of the coupling cases (D = 5 cm) in the walled 20 cm box on n x n nodes; the
operators, their identities and the two interiors are jellywarp.sbp's (its modules' docstrings).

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

import numpy as np

from jellywarp import potential
from jellywarp.sbp.lattice import Lattice
from jellywarp.sbp.projection import Projection

BOX, R, RHO = 0.2, 0.025, 1000.0


def cylinder(n, offset=0.0):
    """The coupling cases' cylinder in the walled 20 cm box on n x n nodes, its centre moved
    ``offset`` spacings along x and 0.613 of that along y from the box's centre (the circle of
    radius R at 8 sides a spacing)."""
    h = BOX / n
    centre = (BOX / 2 + offset * h, BOX / 2 + 0.613 * offset * h)
    polygon = potential.polygon_circle(R, int(np.ceil(8 * 2 * np.pi * R / h)), centre)
    return Lattice((n, n), h, polygon, radius=R, centre=centre)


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
    Lp = -(P.laplacian() @ p - P.wall_flux(grad_p(g.q))) / g.V   # D G p, exact Neumann data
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
            g = cylinder(n, a.offset)
            runs = [Projection(g, interior="wide"), Projection(g, interior="compact"),
                    Projection(g, interior="compact", blend=(-2.0, -1.0))]
            print(f"| {n} x {n} | {2 * g.radius / g.h:g} | "
                  + ", ".join(f"{P.K.nnz / g.N:.1f}" for P in runs) + " | "
                  + ", ".join(f"{P.seconds['factor']:.3f}" for P in runs)
                  + f" | {runs[0].seconds['weights']:.2f} |", flush=True)
        return 0
    for n in (int(s) for s in a.grids.split(",")):
        g = cylinder(n, a.offset)
        P = Projection(g, interior=a.interior, stab=a.stab)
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
