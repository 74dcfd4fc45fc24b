"""The near-wall operators beside a cut cylinder at rest, and a host prototype of eq. 9's rows
next to the wall as a quadratic least-squares fit that takes the wall's Neumann data
(LSMPS-type, Tamai & Koshizuka 2014): issue 18, item 2.

    python tools/near_wall_fit.py consistency --grids 50,100,200 [--set key=value ...]
    python tools/near_wall_fit.py added-mass --grids 50,100,200,400 [--offset 0.37] [--set ...]
    python tools/near_wall_fit.py divergence --grids 50,100 --set method.pressure_rows=fit [...]
    python tools/near_wall_fit.py gain --set method.pressure_rows=fit [...]

``consistency``: the operators the step uses, on smooth manufactured fields at the water nodes
within 3 h of the wall (layers 0-1 h and 1-3 h): the cut gradient (eq. 4), the closed one
(method.wall_gradient = closed), the divergence balance eq. 9's right side is built from (the
cut eq. 7 plus the wall's flux through the Shepard stencils), eq. 9's cut Laplacian alone and
with the exact wall Neumann flux, and the projection's defect L - D G (zero for an exact
projection). Errors relative to the field's largest gradient, Laplacian or divergence; the
order from the last two grids.

``added-mass``: the cylinder of coupling_cases accelerated from rest in the walled 20 cm box
(D = 5 cm), against the panel method's added mass (jellywarp.potential) for the same box and
centre. Columns: the code's own implicit-drive added mass; the same matrix and right side
solved here (a check of this pipeline); and the fit rows: at each water node with a cut pair,
eq. 9's row is the Laplacian H_xx + H_yy of the weighted least-squares quadratic through its
kept neighbours (eq. 2's weights) and the wall's Neumann condition dP/dn = -rho a.n at the wall
elements it sees (weight w(r) ds/h each), the Neumann data on the right side; the wall
pressure is each stencil node's fit extrapolated to the element, averaged with the Shepard
weights (or, a column more, the Shepard average of the nodes' pressures as the code reads
it). The rest of eq. 9 (the water's MPS rows, the box's ghosts, the border) is the code's.

``divergence``: the struck cylinder of `report coupling`'s divergence case (20 steps of 10 ms)
with method.pressure_rows = fit: max over the steps of max|div u**| h / U at the fit rows by the
fit's own divergence (kernels/wall_fit.fit_divergence, the operator eq. 9's right side uses
there), at the other water nodes by eq. 7, and eq. 7 everywhere (the step record's figure).

``gain``: power iteration of the step's pressure, solve and projection phases (u* -> u**, as
tests/test_wall_gradient.py does) beside the coasting cylinder (40 x 40, dt = 6.25 ms): the
largest gain of a projection and the share of its mode within 2 h of the contour.
"""

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl
import warp as wp

from jellywarp import potential
from jellywarp.reports import coupling_cases as cc

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "still_water.toml"
RHO, DT = 1000.0, 1e-3


def eq2(r, re):
    """Eq. 2's weight, dimensionless."""
    s = 2.0 * np.asarray(r) / re
    return np.where(s < 1, 2 - s * s, np.where(s < 2, (s - 2) ** 2, 0.0))


@dataclass
class Near:
    """One grid's cylinder after placement: nodes, pairs, wall elements and their stencils."""

    batch: object
    h: float
    centre: np.ndarray
    x: np.ndarray
    nbr: np.ndarray
    count: np.ndarray
    re: np.ndarray
    n0: np.ndarray
    lam: np.ndarray
    column: np.ndarray
    cut: np.ndarray
    active: np.ndarray
    distance: np.ndarray
    xe: np.ndarray        # (E, 2) wall element midpoints
    ne: np.ndarray        # (E, 2) outward normals
    ds: np.ndarray        # (E,) lengths
    stencil: list         # per element: (nodes, Shepard weights)

    def kept(self, i):
        """Node i's kept neighbours: (matrix columns, offsets x_j - x_i)."""
        ks = [k for k in range(self.count[i]) if self.cut[i, k] == 0
              and self.active[self.column[self.nbr[i, k]]]]
        j = self.nbr[i, ks]
        return self.column[j], self.x[j] - self.x[i]


def place(n: int, sets=(), offset: float = 0.0) -> Near:
    """The coupling cases' cylinder at n x n nodes, its centre ``offset`` spacings off the box's
    (along x, and 0.613 of it along y), the step run up to eq. 9's solve."""
    size = 0.2
    for s in sets:
        if s.startswith("domain.size="):
            size = float(s.split("[")[1].split(",")[0])
    h = size / n
    centre = np.array([size / 2 + offset * h, size / 2 + 0.613 * offset * h])
    batch = cc._cylinder(SCENE, (n, n), DT, 1, cc.V0, sets, centre=tuple(centre))
    batch.advance_to("pressure")
    m, bd = batch.model, batch.bodies
    st, wl = bd.stroke, bd.wall
    E = int(st.wall_count.numpy()[0, 0])
    cnt, idx, psi = wl.count.numpy()[0], wl.index.numpy()[0], wl.psi.numpy()[0]
    where = bd.body.origin.numpy()[0] + np.array([0.0, bd.body.y.numpy()[0]])
    return Near(batch, h, centre, m.x.numpy(), m.nbr.numpy(), m.count.numpy(), m.re.numpy(),
                m.n0.numpy(), m.lam.numpy(), np.asarray(m.column), bd.cut.numpy()[0],
                bd.active.numpy()[0] == 1, bd.distance.numpy()[0],
                st.wall_x.numpy()[0, 0, :E] + where, st.wall_n.numpy()[0, 0, :E],
                st.wall_ds.numpy()[0, 0, :E],
                [(idx[e, :cnt[e]], psi[e, :cnt[e]]) for e in range(E)])


# ------------------------------------------------------------------ the operators the step uses
def grad_cut(g: Near, f, i):
    c, r = g.kept(i)
    d2 = (r * r).sum(1)
    return (r * ((f[c] - f[i]) / d2 * eq2(np.sqrt(d2), g.re[i]))[:, None]).sum(0) * 2 / g.n0[i]


def div_cut(g: Near, v, i):
    c, r = g.kept(i)
    d2 = (r * r).sum(1)
    return ((v[c] - v[i]) * r).sum(1) @ (eq2(np.sqrt(d2), g.re[i]) / d2) * 2 / g.n0[i]


def lap_cut(g: Near, f, i):
    c, r = g.kept(i)
    return (f[c] - f[i]) @ eq2(np.linalg.norm(r, axis=1), g.re[i]) * 4 / (g.lam[i] * g.n0[i])


def scatter(g: Near, per_element):
    """sum_e psi_ie value_e ds_e / A at every node (the adjoint of the Shepard stencils)."""
    out = np.zeros((len(g.x),) + np.shape(per_element)[1:])
    for e, (nodes, psi) in enumerate(g.stencil):
        np.add.at(out, nodes, np.multiply.outer(psi, per_element[e]) * g.ds[e] / g.h ** 2)
    return out


def shepard(g: Near, f):
    """f at each wall element by its Shepard stencil."""
    return np.array([psi @ f[nodes] for nodes, psi in g.stencil])


def consistency(g: Near) -> dict:
    """Each operator's error at the water nodes within 3 h of the wall, relative to the field's
    scale; also the nodes' distance from the wall in spacings."""
    k = 2 * np.pi / 0.08
    x = g.x
    p = np.sin(k * x[:, 0] + 0.3) * np.cos(0.7 * k * x[:, 1] - 0.2)

    def grad_p(z):
        a, b = k * z[..., 0] + 0.3, 0.7 * k * z[..., 1] - 0.2
        return np.stack([k * np.cos(a) * np.cos(b), -0.7 * k * np.sin(a) * np.sin(b)], -1)

    lap_p = -1.49 * k * k * p
    u = np.stack([np.sin(k * x[:, 0]) * np.cos(0.8 * k * x[:, 1]),
                  np.cos(0.6 * k * x[:, 0] + 0.1) * np.sin(k * x[:, 1])], -1)
    div_u = (k * np.cos(k * x[:, 0]) * np.cos(0.8 * k * x[:, 1])
             + k * np.cos(0.6 * k * x[:, 0] + 0.1) * np.cos(k * x[:, 1]))
    u_wall = np.stack([np.sin(k * g.xe[:, 0]) * np.cos(0.8 * k * g.xe[:, 1]),
                       np.cos(0.6 * k * g.xe[:, 0] + 0.1) * np.sin(k * g.xe[:, 1])], -1)
    rows = np.where(g.active & (g.distance < 3 * g.h))[0]
    need = sorted({c for i in rows for c in g.kept(i)[0]} | set(rows))
    g_cut = np.zeros((len(x), 2))
    for i in need:
        g_cut[i] = grad_cut(g, p, i)
    g_wall = np.zeros((len(x), 2))
    pe = shepard(g, p)
    for e, (nodes, psi) in enumerate(g.stencil):   # closed: -sum_e psi (P_e - P_i) n ds / A
        g_wall[nodes] -= (psi * (pe[e] - p[nodes]))[:, None] * g.ne[e] * g.ds[e] / g.h ** 2
    g_closed = g_cut + g_wall
    neumann = scatter(g, (grad_p(g.xe) * g.ne).sum(1))
    flux = scatter(g, ((shepard(g, u) - u_wall) * g.ne).sum(1))
    scale_g = np.abs(grad_p(x)).max()
    scale_l, scale_d = np.abs(lap_p).max(), np.abs(div_u).max()
    out = {name: [] for name in ("gradient, cut", "gradient, closed", "divergence balance",
                                 "Laplacian, cut", "Laplacian + Neumann flux",
                                 "defect L - D G, cut", "defect L - D G, closed",
                                 "gradient, fit rows", "Laplacian, fit rows")}
    near = fits(g, rows)
    dpdn = (grad_p(g.xe) * g.ne).sum(1)
    defect = {}
    for tag, grad in (("cut", g_cut), ("closed", g_closed)):
        defect[tag] = scatter(g, (shepard(g, grad) * g.ne).sum(1))
    for i in rows:
        lc = lap_cut(g, p, i)
        out["gradient, cut"].append(np.linalg.norm(g_cut[i] - grad_p(x[i])) / scale_g)
        out["gradient, closed"].append(np.linalg.norm(g_closed[i] - grad_p(x[i])) / scale_g)
        out["divergence balance"].append(abs(div_cut(g, u, i) + flux[i] - div_u[i]) / scale_d)
        out["Laplacian, cut"].append(abs(lc - lap_p[i]) / scale_l)
        out["Laplacian + Neumann flux"].append(abs(lc - neumann[i] - lap_p[i]) / scale_l)
        for tag, grad in (("cut", g_cut), ("closed", g_closed)):
            d = div_cut(g, grad, i) + defect[tag][i]
            out[f"defect L - D G, {tag}"].append(abs(lc - d) / scale_l)
        c = near[int(i)].coefficients(p, i, dpdn, g.h)
        out["gradient, fit rows"].append(np.linalg.norm(c[:2] / g.h - grad_p(x[i])) / scale_g)
        out["Laplacian, fit rows"].append(abs((c[2] + c[4]) / g.h ** 2 - lap_p[i]) / scale_l)
    return {"distance": g.distance[rows] / g.h, **{k: np.array(v) for k, v in out.items()}}


# ------------------------------------------------------------------------ the fit rows (host)
def basis(r):
    """The quadratic basis without the constant at offsets r [h]: (5,) or (m, 5)."""
    r = np.atleast_2d(r)
    return np.stack([r[:, 0], r[:, 1], 0.5 * r[:, 0] ** 2, r[:, 0] * r[:, 1],
                     0.5 * r[:, 1] ** 2], 1)


def normal_basis(n, r):
    """h times the basis' derivative along n at offsets r [h]."""
    n, r = np.atleast_2d(n), np.atleast_2d(r)
    return np.stack([n[:, 0], n[:, 1], n[:, 0] * r[:, 0], n[:, 0] * r[:, 1] + n[:, 1] * r[:, 0],
                     n[:, 1] * r[:, 1]], 1)


@dataclass
class Fit:
    """Node i's weighted least-squares quadratic: coefficients c = inv (B_w dP + N_w h g)."""

    inv: np.ndarray       # (5, 5)
    columns: np.ndarray   # kept neighbours' columns
    b_w: np.ndarray       # (5, m) their weighted basis
    elements: np.ndarray  # the wall elements it sees
    n_w: np.ndarray       # (5, k) their weighted normal basis

    def coefficients(self, p, i, dpdn, h):
        rhs = self.b_w @ (p[self.columns] - p[i])
        if len(self.elements):
            rhs = rhs + self.n_w @ (h * dpdn[self.elements])
        return self.inv @ rhs


def fits(g: Near, nodes) -> dict:
    """The fit of each of ``nodes`` over its kept neighbours and the wall elements whose
    stencils hold it."""
    sees = {}
    for e, (members, _) in enumerate(g.stencil):
        for i in members:
            sees.setdefault(int(i), []).append(e)
    out = {}
    for i in nodes:
        cols, r = g.kept(i)
        w = eq2(np.linalg.norm(r, axis=1), g.re[i])
        q = basis(r / g.h)
        els = np.array(sees.get(int(i), []), dtype=int)
        re_ = g.xe[els] - g.x[i]
        we = eq2(np.linalg.norm(re_, axis=1), g.re[i]) * g.ds[els] / g.h
        nq = normal_basis(g.ne[els], re_ / g.h) if len(els) else np.zeros((0, 5))
        m = (q * w[:, None]).T @ q + (nq * we[:, None]).T @ nq
        out[int(i)] = Fit(np.linalg.inv(m), cols, (q * w[:, None]).T, els, (nq * we[:, None]).T)
    return out


def added_mass(n: int, sets=(), offset: float = 0.0) -> dict:
    """The added mass errors (relative) of the code, of its matrix solved here, and of the fit
    rows, at n x n nodes."""
    g = place(n, sets, offset)
    batch, N, h = g.batch, g.batch.N, g.h
    pat = batch.model.pattern
    matrix = sp.csr_matrix((batch.bodies.values.numpy()[0], pat.columns, pat.row_start),
                           shape=(N + 1, N + 1))
    size = batch.scene.domain.size
    reference = potential.cylinder_added_mass_in_box(cc.R, tuple(g.centre), (0, 0),
                                                     tuple(size), RHO)

    def mass(pe):    # m_a = -F_y / a with F_y = -sum P n_y ds and a = 1/dt (unit V)
        return float((pe * g.ne[:, 1] * g.ds).sum() * DT) / reference - 1.0

    p_scheme = spl.spsolve(matrix.tocsc(), batch.work.rhs_b.numpy()[0, : N + 1])
    scheme = mass(shepard(g, p_scheme))
    cut_rows = [i for i in range(N) if g.active[i] and (g.cut[i, :g.count[i]] != 0).any()]
    near = fits(g, sorted(set(cut_rows) | {int(i) for nodes, _ in g.stencil for i in nodes}))
    dpdn = -RHO / DT * g.ne[:, 1]            # dP/dn = -rho a.n for a unit V over one step
    laplacian = np.array([0, 0, 1, 0, 1]) / h ** 2
    rows, cols, vals = [], [], []
    rhs = np.zeros(N + 1)
    for i in cut_rows:
        f = near[i]
        t = f.inv.T @ laplacian
        alpha = t @ f.b_w
        rows += [i] * (len(alpha) + 2)
        cols += list(f.columns) + [i, N]
        vals += list(alpha) + [-alpha.sum(), pat.level]
        if len(f.elements):
            rhs[i] = -(t @ f.n_w) @ (h * dpdn[f.elements])
    keep = np.ones(N + 1)
    keep[cut_rows] = 0.0
    fitted = sp.diags(keep) @ matrix + sp.csr_matrix((vals, (rows, cols)), shape=matrix.shape)
    p = spl.spsolve(fitted.tocsc(), rhs)
    pe = np.zeros(len(g.ds))
    for e, (nodes, psi) in enumerate(g.stencil):
        for i, w in zip(nodes, psi):
            c = near[int(i)].coefficients(p, i, dpdn, h)
            pe[e] += w * (p[i] + basis((g.xe[e] - g.x[i]) / h)[0] @ c)
    return dict(per_diameter=2 * cc.R / h, code=float(batch.bodies.body.added_mass.numpy()[0])
                / reference - 1.0, scheme=scheme, fit=mass(pe), fit_shepard=mass(shepard(g, p)),
                cut_rows=len(cut_rows))


def divergence(n: int, sets=()) -> dict:
    """The struck cylinder's largest divergence after the projection over 20 steps of 10 ms,
    in units of U / h: at the fit rows by the fit's divergence, elsewhere by eq. 7."""
    from jellywarp.kernels import wall_fit as KF
    batch = cc._cylinder(SCENE, (n, n), 0.01, 30, cc.V0, sets)
    bodies, work, h = batch.bodies, batch.work, batch.scene.domain.size[0] / n
    if not bodies.fit_rows:
        raise SystemExit("divergence needs --set method.pressure_rows=fit")
    fit_rows = other = record = speed = 0.0
    div = wp.zeros((1, batch.N), dtype=wp.float64, device=batch.device)
    scratch = wp.zeros((1, batch.N), dtype=wp.float64, device=batch.device)
    for _ in range(20):
        batch.step()
        speed = max(speed, abs(float(bodies.body.v.numpy()[0])))
        wp.launch(KF.fit_divergence, (1, batch.N), [batch.grid, bodies.presence, bodies.params,
                                                    batch.counters, bodies.fit, work.u_proj,
                                                    div, scratch], device=batch.device)
        rows = bodies.fit.row.numpy()[0] == 2
        water = bodies.active.numpy()[0] == 1
        eq7 = np.abs(work.div_after.numpy()[0])
        fit_rows = max(fit_rows, np.abs(div.numpy()[0][rows]).max())
        other = max(other, eq7[water & ~rows].max())
        record = max(record, eq7[water].max())
    scale = h / speed
    return dict(per_diameter=2 * cc.R / h, fit_rows=fit_rows * scale, other=other * scale,
                record=record * scale)


def projection_map(batch):
    """u* -> u** of the step under way (the pressure, its solve and the projection), as a
    function of the real nodes' u* (added to the step's own): the accumulators zeroed each
    time, as placement does. tests/test_wall_gradient.py uses it too."""
    w, n = batch.work, batch.N
    names = [name for name, _ in batch.phases]
    phases = batch.phases[names.index("pressure"):names.index("projection") + 1]
    ghosts = batch.phases[names.index("predictor")][1][-1]
    base = w.u_star.numpy().copy()

    def project(du):
        u = base.copy()
        u[0, :n] += du
        w.u_star.assign(u)
        ghosts()
        w.acc.zero_()
        batch._run(phases)
        return w.u_proj.numpy()[0, :n].copy()
    return project


def gain(sets=(), iterations: int = 150) -> tuple:
    """The projection's largest gain beside the coasting cylinder after ``iterations`` power
    iterations, and the share of its mode within 2 h of the contour."""
    batch = cc._cylinder(SCENE, (40, 40), 6.25e-3, 3, cc.V0, sets)
    batch.advance_to("predictor")
    n = batch.N
    project = projection_map(batch)
    water = batch.bodies.active.numpy()[0] == 1
    near = batch.bodies.distance.numpy()[0] < 2 * 0.2 / 40
    zero = project(np.zeros((n, 2)))
    x = np.random.default_rng(1).standard_normal((n, 2))
    x[~water] = 0
    x /= np.linalg.norm(x)
    for _ in range(iterations):
        y = (project(1e-3 * x) - zero) / 1e-3
        y[~water] = 0
        largest = np.linalg.norm(y)
        x = y / largest
    return float(largest), float(np.linalg.norm(x[near]) ** 2)


def order(e_coarse, e_fine, n_coarse, n_fine):
    return float(np.log(abs(e_coarse) / abs(e_fine)) / np.log(n_fine / n_coarse))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("consistency", "added-mass", "divergence", "gain"))
    ap.add_argument("--grids", default="50,100,200", help="nodes along the 20 cm box")
    ap.add_argument("--offset", type=float, default=0.0, help="the centre off the box's [h]")
    ap.add_argument("--set", action="append", default=[], help="scene key=value")
    a = ap.parse_args(argv)
    grids = [int(s) for s in a.grids.split(",")]
    print(f"settings: {a.set or 'defaults'}; centre {a.offset} h off the box's")
    if a.what == "gain":
        largest, share = gain(a.set)
        print(f"largest gain of a projection {largest:.5f}; its mode within 2 h: {share:.2f}")
        return 0
    if a.what == "divergence":
        print("| per D | fit rows (the fit's divergence) | other water nodes (eq. 7) "
              "| eq. 7 everywhere |")
        print("| --- | --- | --- | --- |")
        for n in grids:
            r = divergence(n, a.set)
            print(f"| {r['per_diameter']:.1f} | {r['fit_rows']:.4f} | {r['other']:.4f} "
                  f"| {r['record']:.4f} |", flush=True)
        return 0
    if a.what == "added-mass":
        print("| per D | code | its matrix here | fit rows | fit rows, P read by Shepard "
              "| cut rows |")
        print("| --- | --- | --- | --- | --- | --- |")
        done = []
        for n in grids:
            r = added_mass(n, a.set, a.offset)
            done.append((n, r))
            print(f"| {r['per_diameter']:.1f} | {100 * r['code']:+.3f}% "
                  f"| {100 * r['scheme']:+.3f}% | {100 * r['fit']:+.3f}% "
                  f"| {100 * r['fit_shepard']:+.3f}% | {r['cut_rows']} |",
                  flush=True)
        if len(done) > 1:
            (n1, r1), (n2, r2) = done[0], done[-1]
            print(f"order over the grids: code {order(r1['code'], r2['code'], n1, n2):.2f}, "
                  f"fit rows {order(r1['fit'], r2['fit'], n1, n2):.2f}")
        return 0
    results = [consistency(place(n, a.set, a.offset)) for n in grids]
    head = " | ".join(f"{2 * cc.R * n / 0.2:.1f}/D max, rms" for n in grids)
    print(f"| operator | layer | {head} | order (max, rms) |")
    print("| --- | --- |" + " --- |" * (len(grids) + 1))
    for name in results[0]:
        if name == "distance":
            continue
        for lo, hi in ((0, 1), (1, 3)):
            stats = []
            for r in results:
                v = r[name][(r["distance"] >= lo) & (r["distance"] < hi)]
                stats.append((v.max(), np.sqrt((v ** 2).mean())))
            cells = " | ".join(f"{m:.3g}, {s:.3g}" for m, s in stats)
            o = (order(stats[-2][0], stats[-1][0], grids[-2], grids[-1]),
                 order(stats[-2][1], stats[-1][1], grids[-2], grids[-1])) if len(grids) > 1 else ()
            print(f"| {name} | {lo}-{hi} h | {cells} | " + ", ".join(f"{x:+.2f}" for x in o) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
