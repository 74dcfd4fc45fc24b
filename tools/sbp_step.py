"""The summation-by-parts projection of tools/near_wall_sbp.py inside the code's step, on the
host, for one body in the walled 20 cm box (the coupling cases' cylinder, the oscillating
cylinder, the bell): eq. 9's pressure, solve and eq. 8's projection are replaced, every step, by

    K phi = Q^T u* - d_w - d U,   u** = u* - G phi,   p = rho phi / dt,

d = E^T W n_y (a unit velocity along y), d_w = E^T W (n . w) (the stroke's deformation velocity
w at the Gauss points, its net flux taken out), U the prescribed velocity or, free, the bordered
system's U = U* + rho / M d^T phi (U* the body's velocity plus dt / M times the viscous pairs'
force), solved as phi = phi_a + U phi_b. The operators are rebuilt at the body's place every
step. The placement, the predictor, the move, the remap and the record are the code's (issue
18, item 2: the projection in time, before it goes on the device). The scene checks ask
method.wall_gradient = closed for the increment remap beside a [body]: set it; the gradient it
names is replaced here.

    python tools/sbp_step.py coasting [--dts 0.1,0.025,0.00625] [--set key=value ...]
    python tools/sbp_step.py struck --grids 50,100 [--set ...]
    python tools/sbp_step.py oscillating --grids 8,12 [--set ...]
    python tools/sbp_step.py swim --grids 100,150 [--set ...]

``coasting``: the coupling case (40 x 40, V(2 s) / V1 at each dt; its known answer: the same
whatever dt). ``struck``: the struck cylinder's first 20 steps of 10 ms (n nodes along the box):
V1, the largest divergence after the projection (D u**, h / U) within 2 h of the wall and
elsewhere. ``oscillating``: scenes/validation/cylinder_oscillating.toml at n nodes per D: C_d
and C_i by Morison's equation over cycles 2 on, from the pressure force d^T phi rho / dt plus
the viscous pairs'. ``swim``: scenes/aurelia.toml at n x n nodes: the distance at the run's end.
``--interior wide | compact``: near_wall_sbp's K away from the wall.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import near_wall_sbp as S  # noqa: E402

from jellywarp.batch import Batch  # noqa: E402
from jellywarp.kernels.layout import ACC_VISCOUS_Y  # noqa: E402
from jellywarp.reports import coupling_cases as cc  # noqa: E402
from jellywarp.run import creature_of  # noqa: E402
from jellywarp.scene import load_scene  # noqa: E402

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "still_water.toml"


class SbpStep:
    """A batch of one body whose pressure, solve and projection phases are the SBP
    projection's, computed here every step (its log: the body's velocity, the divergence left,
    the force)."""

    def __init__(self, batch, interior="wide", mu=0.1):
        scene = batch.scene
        if batch.B != 1 or tuple(scene.domain.size) != (S.BOX, S.BOX) or len(
                set(scene.domain.resolution)) != 1:
            raise SystemExit("one body in the 20 cm box, square cells, only")
        if any(batch.model.grid.periodic) or np.any(np.asarray(batch.model.force) != 0):
            raise SystemExit("a walled box without body force only")
        self.batch, self.n = batch, scene.domain.resolution[0]
        self.viscous = scene.method.wall_viscosity in ("pairs", "extrapolated")
        self.motion = getattr(batch.bodies, "motion", None)
        self.prescribed = self.motion is not None and int(self.motion.prescribed.numpy()[0])
        self.log = []
        self.interior, self.mu = interior, mu
        names = [name for name, _ in batch.phases]
        first, proj = names.index("pressure"), names.index("projection")
        keep_ghosts = batch.phases[proj][1][-2:]     # ghost_vectors(u**) and eq. 7's div
        batch.phases = (batch.phases[:first] + [("solve", [self])]
                        + [("projection", keep_ghosts)] + batch.phases[proj + 1:])

    def deformation(self, g, dt):
        """The wall's deformation velocity at g's Gauss points (the stroke's vertices from this
        row to the next, linear along each edge), its net flux taken out (the bell's area
        changes by 2e-9 of itself over a cycle; the walled box's water cannot)."""
        table, b = self.batch.bodies.tables[0], self.batch
        row = int(b.counters.step.numpy()[0]) % table.rows
        v = (table.contour[(row + 1) % table.rows] - table.contour[row]) / dt
        f = np.tile(S.GAUSS, len(v))[:, None]
        edge = g.edge_of_q
        vq = (1 - f) * v[edge] + f * v[(edge + 1) % len(v)]
        un = (vq * g.nq).sum(1)
        un -= (g.w @ un) / g.w.sum()
        return un[:, None] * g.nq

    def __call__(self):
        b = self.batch
        w, bodies, body, N = b.work, b.bodies, b.bodies.body, b.N
        active = bodies.active.numpy()[0, :N] == 1
        contour = bodies.contour.numpy()[0]
        centre = contour.mean(0)
        radii = np.linalg.norm(contour - centre, axis=1)
        circle = radii.std() < 1e-9 * radii.mean()
        g = S.Lattice(self.n, centre, polygon=contour, water=active,
                      radius=float(radii.mean()) if circle else None)
        P = S.Projection(g, interior=self.interior, mu=self.mu)
        u_star = w.u_star.numpy()[0]
        us = u_star[:N][active]
        dt, M = float(w.dt.numpy()[0]), float(body.mass.numpy()[0])
        v_old = float(body.v.numpy()[0])
        force = float(w.acc.numpy()[0, ACC_VISCOUS_Y]) if self.viscous else 0.0
        u_body = v_old + dt * force / M
        d = P.wall_flux(np.tile([0.0, 1.0], (len(g.q), 1)))
        shape = self.deformation(g, dt)
        d_shape = P.wall_flux(shape)
        phi_a, phi_b = P.solve(-P.div_h(us) - d_shape), P.solve(-d)
        r = S.RHO / M
        if self.prescribed:
            table = self.motion.velocity.numpy()[0]
            v_new = float(table[min(int(b.counters.step.numpy()[0]), len(table) - 1)])
        else:
            v_new = (u_body + r * d @ phi_a) / (1.0 - r * d @ phi_b)
        phi = phi_a + v_new * phi_b
        grad = np.stack([P.Gx @ phi, P.Gy @ phi], 1)
        u_proj = u_star.copy()
        u_proj[:N][active] = us - grad
        u_proj[:N][~active] = (0.0, v_new)
        w.u_proj.assign(u_proj[None])
        p = np.zeros(w.p_next.shape[1])
        p[:N][active] = S.RHO * phi / dt
        w.p_next.assign(p[None])
        for name, value in (("v_implicit", v_new), ("v_pressure", v_new),
                            ("added_mass", -S.RHO * d @ phi_b),
                            ("force_wall", S.RHO / dt * d @ phi)):
            getattr(body, name).assign(np.array([value]))
        div = P.div_h(us - grad) + d * v_new + d_shape    # V D u** with the wall moving
        near = g.dist < 2 * g.h
        self.log.append(dict(v=v_new, div_near=np.abs(div[near] / g.V[near]).max(),
                             div_far=np.abs(div[~near] / g.V[~near]).max(), h=g.h,
                             force=S.RHO / dt * d @ phi + force, dt=dt,
                             wall_speed=abs(v_new) + np.linalg.norm(shape, axis=1).max()))


def coasting(dts, sets, interior):
    """The coupling cases' coasting cylinder at each dt: V(2 s) / V1 and its range."""
    out = []
    for dt in dts:
        start = time.perf_counter()
        steps = int(round(2.0 / dt))
        batch = cc._cylinder(SCENE, (40, 40), dt, steps, cc.V0, sets)
        sbp = SbpStep(batch, interior)
        for _ in range(steps):
            batch.step()
        v = [e["v"] for e in sbp.log]
        out.append((dt, steps, float(batch.bodies.body.v.numpy()[0]) / v[0],
                    time.perf_counter() - start, min(v) / v[0], max(v) / v[0]))
        print(f"| {dt} | {steps} | {out[-1][2]:.4f} | {out[-1][4]:.4f}, {out[-1][5]:.4f} "
              f"| {out[-1][3]:.0f} s |", flush=True)
    return out


def struck(grids, sets, interior):
    """The struck cylinder's first 20 steps of 10 ms at n x n nodes: V1 and the divergence."""
    for n in grids:
        batch = cc._cylinder(SCENE, (n, n), 0.01, 20, cc.V0, sets)
        sbp = SbpStep(batch, interior)
        for _ in range(20):
            batch.step()
        log = sbp.log
        speed = max(abs(e["v"]) for e in log)
        h = log[0]["h"]
        print(f"| {2 * cc.R / h:.1f} | {log[0]['v']:.6f} | "
              f"{max(e['div_near'] for e in log) * h / speed:.2e} | "
              f"{max(e['div_far'] for e in log) * h / speed:.4f} |", flush=True)


def oscillating(per_diameters, sets, interior):
    """scenes/validation/cylinder_oscillating.toml at ``per_diameters``: C_d and C_i of
    Morison's equation over cycles 2 on, from the force the SBP step gives (pressure d^T phi
    rho / dt plus the viscous pairs')."""
    path = SCENE.parent / "validation" / "cylinder_oscillating.toml"
    for per_d in per_diameters:
        start = time.perf_counter()
        base = load_scene(path, list(sets))
        n = round(base.domain.size[0] * per_d / base.body.diameter)
        scene = load_scene(path, [*sets, f"domain.resolution=[{n},{n}]"])
        creature = creature_of(scene)
        batch = Batch(scene, [creature], "cpu")
        sbp = SbpStep(batch, interior)
        for _ in range(creature.steps):
            batch.step()
        log = sbp.log
        t = np.cumsum([e["dt"] for e in log])
        cd, ci = cc.morison(t, np.array([e["v"] for e in log]),
                            np.array([e["force"] for e in log]), S.RHO, scene.body.diameter,
                            1.0 / scene.body.frequency)
        print(f"| {per_d} | {n} | {len(log)} | {cd:.4f} | {ci:.4f} "
              f"| {time.perf_counter() - start:.0f} s |", flush=True)


def swim(resolutions, sets, interior, mu=0.1):
    """scenes/aurelia.toml at n x n nodes (the 20 cm box) with ``sets``: the bell's distance
    [mm] at the run's end with the SBP step, and the largest divergence it left within 2 h of
    the wall (h / U, U the wall's largest speed: the body's plus the deformation's)."""
    path = SCENE.parent / "aurelia.toml"
    for n in resolutions:
        start = time.perf_counter()
        scene = load_scene(path, [*sets, f"domain.resolution=[{n},{n}]"])
        creature = creature_of(scene)
        batch = Batch(scene, [creature], "cpu")
        sbp = SbpStep(batch, interior, mu)
        for _ in range(creature.steps):
            batch.step()
        body, log = batch.bodies.body, sbp.log
        speed = max(e["wall_speed"] for e in log)
        div = max(e["div_near"] for e in log) * log[0]["h"] / speed
        y = float(body.y.numpy()[0] + body.shift.numpy()[0])
        status = int(batch.state.status.numpy()[0])
        print(f"| {200 / n:.3g} mm | {creature.steps} | {1000 * y:.4f} | {div:.1e} | {status} "
              f"| {time.perf_counter() - start:.0f} s |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("coasting", "struck", "oscillating", "swim"))
    ap.add_argument("--interior", choices=("wide", "compact"), default="wide")
    ap.add_argument("--mu", type=float, default=0.1,
                    help="swim: the weights' change penalty of near_wall_sbp.sbp_gradient")
    ap.add_argument("--dts", default="0.1,0.025,0.00625")
    ap.add_argument("--grids", default="50,100", help="struck, swim: nodes along the box; "
                    "oscillating: nodes per D")
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args(argv)
    print(f"settings: {a.set or 'defaults'}")
    if a.what == "swim":
        print("| h | steps | distance [mm] | max D u** h / U within 2 h | status | wall |")
        print("| --- | --- | --- | --- | --- | --- |")
        swim([int(x) for x in a.grids.split(",")], a.set, a.interior, a.mu)
    elif a.what == "oscillating":
        print("| per D | nodes | steps | C_d (2.09) | C_i (1.45) | wall |")
        print("| --- | --- | --- | --- | --- | --- |")
        oscillating([int(x) for x in a.grids.split(",")], a.set, a.interior)
    elif a.what == "coasting":
        print("| dt [s] | steps | V(2 s) / V1 | min, max V / V1 | wall |")
        print("| --- | --- | --- | --- | --- |")
        coasting([float(x) for x in a.dts.split(",")], a.set, a.interior)
    else:
        print("| per D | V1 [m/s] | max D u** h / U within 2 h | elsewhere |")
        print("| --- | --- | --- | --- |")
        struck([int(x) for x in a.grids.split(",")], a.set, a.interior)
    return 0


if __name__ == "__main__":
    sys.exit(main())
