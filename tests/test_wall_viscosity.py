"""The no-slip wall's viscous stress in eq. 5's pairs the body cuts (kernels.wall_viscosity,
method.wall_viscosity): the discrete Laplacian beside a cut cylinder against a manufactured
field's (bounded in the first layer with the wall at its own distance, growing as 1/h with
it at the cut neighbour), the wall's viscous force against the field's wall flux, and the
kernel beside a deforming bell against a NumPy transcription, with conservation."""

from pathlib import Path

import numpy as np
import pytest

from jellywarp import stroke as strokes
from jellywarp.batch import Batch, Creature
from jellywarp.kernels.layout import ACC_VISCOUS_X, ACC_VISCOUS_Y
from jellywarp.run import creature_of
from jellywarp.scene import load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"
R = 0.025
SLOPE, CURVE = 1.0, 30.0   # u_y = SLOPE (r - R) + CURVE (r - R)^2, zero on the wall


def _weight(r, re):
    s = 2.0 * r / re
    return 2 - s * s if s < 1 else ((s - 2) ** 2 if s < 2 else 0.0)


def _manufactured(n: int, mode: str):
    """At n x n nodes of the 20 cm box, a cylinder of radius R at rest: the full discrete
    Laplacian of u_y (kept pairs in NumPy, the wall's pairs from the kernel, nu so small that
    its implicit denominator is 1 to 1e-12) minus the analytic f'' + f'/r at the water nodes
    within 1 h of the contour, and the wall's viscous force over rho nu 2 pi R SLOPE."""
    scene = load_scene(SCENES / "still_water.toml", [f"domain.resolution=[{n},{n}]",
                       f"method.wall_viscosity={mode}", "fluid.viscosity=1e-12"])
    h = 0.2 / n
    batch = Batch(scene, [Creature(1e-3, 3, strokes.rigid(strokes.circle(R, 512), 0.5 * h),
                                   origin=(0.1, 0.1), v0=0.0)], "cpu")
    batch.advance_to("placement")
    m, body, w, N = batch.model, batch.bodies, batch.work, batch.N
    x = m.x.numpy()[:N]
    r = np.linalg.norm(x - np.array([0.1, 0.1 + float(body.body.y.numpy()[0])]), axis=1)
    f = SLOPE * (r - R) + CURVE * (r - R) ** 2
    u = np.zeros_like(batch.state.u.numpy())
    u[0, :N, 1] = f
    batch.state.u.assign(u)
    w.u_star.zero_()
    w.acc.zero_()
    for action in body.predictor(batch):
        action()
    wall = w.u_star.numpy()[0, :N, 1] / (m.nu * float(w.dt.numpy()[0]))
    nbr, count, re = m.nbr.numpy(), m.count.numpy(), m.re.numpy()
    lam, n0 = m.lam.numpy(), m.n0.numpy()
    act, cut, dist = body.active.numpy()[0], body.cut.numpy()[0], body.distance.numpy()[0]
    errors = []
    for i in np.flatnonzero((act == 1) & (dist < h)):
        kept = sum((f[nbr[i, k]] - f[i]) * _weight(np.linalg.norm(x[nbr[i, k]] - x[i]), re[i])
                   for k in range(count[i]) if not cut[i, k])
        exact = 2 * CURVE + (SLOPE + 2 * CURVE * (r[i] - R)) / r[i]
        errors.append(kept * 4.0 / (lam[i] * n0[i]) + wall[i] - exact)
    force = w.acc.numpy()[0, ACC_VISCOUS_Y] / (m.rho * m.nu * 2 * np.pi * R * SLOPE)
    return np.abs(errors).max(), force


def test_wall_laplacian_manufactured():
    """With the wall at its own distance (extrapolated) the first layer's Laplacian error stays
    of the field's curvature whatever h (measured max 17.4 and 18.4 against an exact value
    about 100, at 10 and 20 nodes per D) and the wall's force converges to the wall flux at
    first order, the error the curvature's, CURVE h / SLOPE (1.184, 1.089); with the wall at
    the cut neighbour (pairs) the error grows as 1/h (79, 178)."""
    coarse, fine = _manufactured(40, "extrapolated"), _manufactured(80, "extrapolated")
    assert coarse[0] < 25.0 and fine[0] < 25.0
    assert abs(fine[1] - 1) < 0.12 and abs(fine[1] - 1) < 0.6 * abs(coarse[1] - 1)
    pairs = _manufactured(80, "pairs")
    assert pairs[0] > 4 * fine[0]


def _crossing(p, q, centres, normals, ds, velocities):
    """NumPy: where the ray from p through q first meets the wall elements, (s, W)."""
    d = q - p
    tangent = np.stack([-normals[:, 1], normals[:, 0]], axis=1)
    across = d[0] * tangent[:, 1] - d[1] * tangent[:, 0]
    c = centres - p
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (c[:, 0] * tangent[:, 1] - c[:, 1] * tangent[:, 0]) / across
        t = (c[:, 0] * d[1] - c[:, 1] * d[0]) / across
    hit = (across != 0) & (s > 0) & (np.abs(t) <= 0.5 * ds * (1 + 1e-9))
    if not hit.any():
        return None
    e = np.flatnonzero(hit)[np.argmin(s[hit])]
    return s[e], velocities[e]


@pytest.mark.parametrize("mode", ["pairs", "extrapolated"])
def test_bell_viscous_pairs_against_numpy(mode):
    """eq. 5's water-bell pairs after 6 steps of aurelia_small: every pair the bell cuts (to
    the nodes under it or in its band, and across its membrane where it is thinner than a
    pair) takes the velocity of the wall element nearest its midpoint (pairs) or of the one
    its ray first meets, with the wall at that distance, implicit in the node (extrapolated),
    the deformation's velocity included; the recorded viscous force and the water's u* change
    are the NumPy transcription's, and they cancel."""
    scene = load_scene(SCENES / "aurelia_small.toml", [f"method.wall_viscosity={mode}"])
    batch = Batch(scene, [creature_of(scene)], "cpu")
    for _ in range(6):
        batch.step()
    batch.advance_to("placement")
    m, body, w = batch.model, batch.bodies, batch.work
    x, nbr, count = m.x.numpy(), m.nbr.numpy(), m.count.numpy()
    re, lam, n0 = m.re.numpy(), m.lam.numpy(), m.n0.numpy()
    act, cut = body.active.numpy()[0], body.cut.numpy()[0]
    dist = body.distance.numpy()[0]
    u = batch.state.u.numpy()[0]
    table, step = body.tables[0], int(batch.state.step_count.numpy()[0])
    row = step % table.rows
    count_w = table.wall_count[row]
    place = body.body.origin.numpy()[0] + np.array([0.0, float(body.body.y.numpy()[0])])
    walls = table.wall_x[row, :count_w] + place
    v = float(body.body.v.numpy()[0])
    wall_v = table.wall_v[row, :count_w] + np.array([0.0, v])
    dt = float(w.dt.numpy()[0])
    du = np.zeros((batch.N, 2))
    moving = beyond = missed = 0
    for i in np.flatnonzero((act == 1) & (dist <= body.reach)):
        lap, stiffness = np.zeros(2), 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            if cut[i, k] and j < batch.N:
                wgt = _weight(np.linalg.norm(x[j] - x[i]), re[i])
                e = np.argmin(np.linalg.norm(walls - 0.5 * (x[i] + x[j]), axis=1))
                wv = wall_v[e]
                if mode == "extrapolated":
                    met = _crossing(x[i], x[j], walls, table.wall_n[row, :count_w],
                                    table.wall_ds[row, :count_w], wall_v)
                    missed += met is None   # a ray grazing the band: s = 1, the nearest
                    s, wv = (1.0, wv) if met is None else met
                    beyond += s > 1
                    wgt /= s
                    stiffness += wgt
                moving += np.abs(wv - [0.0, v]).max() > 1e-4
                lap += (wv - u[i]) * wgt * 4.0 / (lam[i] * n0[i])
        c = 4.0 / (lam[i] * n0[i])
        du[i] = lap * m.nu * dt / (1 + m.nu * dt * c * stiffness)
    assert moving > 10   # pairs whose wall deforms at over 0.1 mm/s
    if mode == "extrapolated":
        assert beyond > 0   # pairs to band nodes, met beyond them
        print(f"pairs met beyond their node {beyond}, meeting no element {missed}")
    force = -m.rho * m.cell_area * du.sum(axis=0) / dt
    for action in batch.phases[[n for n, _ in batch.phases].index("predictor")][1][:2]:
        action()   # ghosts and the water's own predictor
    plain = w.u_star.numpy()[0, :batch.N].copy()
    for action in body.predictor(batch):
        action()
    acc = w.acc.numpy()[0]
    got = np.array([acc[ACC_VISCOUS_X], acc[ACC_VISCOUS_Y]])
    assert np.allclose(got, force, rtol=1e-9, atol=1e-12 * np.abs(force).max())
    change = w.u_star.numpy()[0, :batch.N] - plain
    assert np.allclose(change, du, rtol=1e-7, atol=1e-18)
    water = m.rho * m.cell_area * change.sum(axis=0) / dt
    assert np.allclose(water + got, 0.0, atol=1e-10 * np.abs(got).max())


if __name__ == "__main__":   # the table of docs/validation.md: python tests/test_wall_viscosity.py
    import sys
    print("mode           per D   first layer max|error|   force / wall flux")
    for wall_mode in ("pairs", "extrapolated"):
        for nodes in map(int, sys.argv[1:] or (40, 80, 160)):
            err, ratio = _manufactured(nodes, wall_mode)
            print(f"{wall_mode:<13} {2 * R / (0.2 / nodes):6.0f} {err:24.2f} {ratio:19.4f}")
