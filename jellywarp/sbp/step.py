"""The batch's pressure, solve and projection with method.pressure_rows = "sbp": for each running
creature, on the host, every step (the operators rebuilt at the body's place)

    K phi = -(V D_h u*) - d_w - d U,   u** = u* - G phi,   p = rho phi / dt,

D_h the divergence's homogeneous part, d = E^T W n_y (a unit velocity along y), d_w =
E^T W (n . w) (the stroke's deformation velocity w at the Gauss points, its net flux taken
out), U the body's velocity: prescribed, or free by the bordered system of the implicit drive,
U = U* + (rho / M) d^T phi (U* the body's velocity plus dt / M times the viscous pairs' force),
solved as phi = phi_a + U phi_b. Under a body force f_w along walled axes the hydrostatic
pressure's potential dt f_w.x, on which G, D and E are exact, is taken out of u* before the
solve and put back into P, the body's force and its drive (u** = u* - dt f_w - G phi'): the
box walls' folded pairs hold dP/dn = 0, so solved through K a uniform u* beside a held
cylinder keeps half of itself (max |u**| = 0.50 |u*| at 12.5 and 25 per D). The placement,
the predictor, the move, the remap and the record stay the code's; eq. 9's right side is still
computed for the divergence before the projection it records, and the divergence after is
D u** of this projection."""

from collections import deque

import numpy as np

from jellywarp.errors import SceneError
from jellywarp.kernels.layout import ACC_PRESSURE_X, ACC_VISCOUS_Y, FAILED, FAULT_SBP, RUNNING
from jellywarp.sbp.lattice import GAUSS, Lattice
from jellywarp.sbp.projection import Projection


class SbpProjection:
    """The host action that replaces eq. 9's pressure, solve and projection of a batch of
    bodies (its ``log``: per step and creature, the body's velocity, the divergence left beside
    the wall and elsewhere, the pressure force, the seconds it took). A creature whose operators
    cannot be built (too few water nodes beside its wall, say) fails with FAULT_SBP, the reason
    in ``failures``; the others go on."""

    def __init__(self, batch):
        method = batch.scene.method
        self.batch, self.interior, self.mu = batch, method.sbp_interior, method.sbp_weight_penalty
        self.viscous = method.wall_viscosity in ("pairs", "extrapolated")
        self.motion = getattr(batch.bodies, "motion", None)
        self.prescribed = (self.motion.prescribed.numpy() if self.motion is not None
                           else np.zeros(batch.B, int))
        self.velocity = self.motion.velocity.numpy() if self.motion is not None else None
        self.gravity = (self.motion.gravity.numpy() if self.motion is not None
                        else np.zeros(batch.B))
        self.f_w = np.array([float(c) for c in batch.model.hydrostatic])   # walled body force
        self.last = [None] * batch.B        # each creature's last Projection (to inspect)
        self.failures = {}                  # creature -> why its operators were not built
        self.log = deque(maxlen=4096)       # the last steps' figures

    def deformation(self, b, g, step, dt):
        """The wall's deformation velocity at g's Gauss points (the stroke's vertices from this
        row to the next, linear along each edge), its net flux taken out (the bell's area
        changes by 2e-9 of itself over a cycle; a walled box's water cannot)."""
        table = self.batch.bodies.tables[b]
        row = step % table.rows
        v = (table.contour[(row + 1) % table.rows] - table.contour[row]) / dt
        f = np.tile(GAUSS, len(v))[:, None]
        edge = g.edge_of_q
        vq = (1 - f) * v[edge] + f * v[(edge + 1) % len(v)]
        un = (vq * g.nq).sum(1)
        un -= (g.w @ un) / g.w.sum()
        return un[:, None] * g.nq

    def __call__(self):
        b_, w, bodies = self.batch, self.batch.work, self.batch.bodies
        N, body = b_.N, bodies.body
        status, steps = b_.state.status.numpy(), b_.counters.step.numpy()
        active, contours = bodies.active.numpy()[:, :N] == 1, bodies.contour.numpy()
        u_star, u_proj, p = w.u_star.numpy(), w.u_proj.numpy(), w.p_next.numpy()
        div = w.div_after.numpy()
        dts, mass, v_old = w.dt.numpy(), body.mass.numpy(), body.v.numpy()
        acc = w.acc.numpy()
        out = {name: getattr(body, name).numpy() for name in
               ("v_implicit", "v_pressure", "added_mass", "force_wall")}
        fault, residual = b_.state.fault.numpy(), b_.residual.numpy()
        # the solvable mask: running, and no fault flagged earlier in this step
        for b in np.where((status == RUNNING) & (w.running.numpy() == 1))[0]:
            force = float(acc[b, ACC_VISCOUS_Y]) if self.viscous else 0.0
            try:
                v_new, added, wall, acc[b, ACC_PRESSURE_X], residual[b] = self.project(
                    b, int(steps[b]), active[b], contours[b], u_star[b], float(dts[b]),
                    float(mass[b]), float(v_old[b]) + dts[b] * (force / mass[b] + self.gravity[b]),
                    u_proj[b], p[b], div[b], force)
            except (ValueError, RuntimeError, np.linalg.LinAlgError) as error:
                self.failures[int(b)] = str(error)      # this creature frozen, not the batch
                status[b] = FAILED
                fault[b] = fault[b] or FAULT_SBP          # the step's first fault kept
                continue
            for name, value in (("v_implicit", v_new), ("v_pressure", v_new),
                                ("added_mass", added), ("force_wall", wall)):
                out[name][b] = value
        if self.failures:
            b_.state.status.assign(status)
            b_.state.fault.assign(fault)
        w.acc.assign(acc)
        b_.residual.assign(residual)
        w.u_proj.assign(u_proj)
        w.p_next.assign(p)
        w.div_after.assign(div)
        for name, value in out.items():
            getattr(body, name).assign(value)

    def project(self, b, step, active, contour, u_star, dt, M, u_body, u_proj, p, div, force):
        """One creature's projection, written into its rows of u_proj, p and div; returns the
        body's velocity, its added mass, the wall's pressure force along y and x and the
        solve's relative residual."""
        scene, N = self.batch.scene, self.batch.N
        grid = self.batch.model.grid
        centre = contour.mean(0)
        radii = np.linalg.norm(contour - centre, axis=1)
        circle = radii.std() < 1e-9 * radii.mean()
        g = Lattice((grid.nx, grid.ny), grid.spacing[0], contour, lo=grid.lo, water=active,
                    radius=float(radii.mean()) if circle else None,
                    centre=centre if circle else None, periodic=grid.periodic)
        P = self.last[b] = Projection(g, interior=self.interior, mu=self.mu)
        rho = scene.fluid.density
        # the hydrostatic potential dt f_w.(x - x_c), x_c the water's centroid in V
        x_c = g.V @ g.x / g.V.sum()
        phi_h = dt * (g.x - x_c) @ self.f_w
        us = u_star[:N][active] - dt * self.f_w
        d = P.wall_flux(np.tile([0.0, 1.0], (len(g.q), 1)))
        shape = self.deformation(b, g, step, dt)
        d_shape = P.wall_flux(shape)
        rhs_a, rhs_b = -P.div_h(us) - d_shape, -d
        phi_a, phi_b = P.solve(rhs_a), P.solve(rhs_b)
        residual = max(np.abs(P.K @ phi - rhs).max() / max(np.abs(rhs).max(), 1e-300)
                       for phi, rhs in ((phi_a, rhs_a), (phi_b, rhs_b)))
        if not residual < 1e-6:      # a singular K (water cut off from the rest, say)
            raise ValueError(f"the pressure solve's relative residual is {residual:.3g}")
        if self.prescribed[b]:
            table = self.velocity[b]
            v_new = float(table[min(step, len(table) - 1)])
        else:
            r = rho / M
            v_new = (u_body + r * d @ (phi_a + phi_h)) / (1.0 - r * d @ phi_b)
        phi = phi_a + v_new * phi_b
        projected = us - P.gradient(phi)
        u_proj[:N][active] = projected
        u_proj[:N][~active] = (0.0, v_new)
        phi = phi + phi_h
        p[:] = 0.0
        p[:N][active] = rho * phi / dt
        left = P.div_h(projected) + d * v_new + d_shape       # V D u** with the wall moving
        div[:] = 0.0
        div[:N][active] = left / g.V
        near = g.dist < 2 * g.h
        wall = rho / dt * d @ phi
        wall_x = rho / dt * P.wall_flux(np.tile([1.0, 0.0], (len(g.q), 1))) @ phi   # held in x
        self.log.append(dict(creature=int(b), step=step, v=v_new, h=g.h, dt=dt,
                             div_near=float(np.abs(div[:N][active][near]).max()),
                             div_far=float(np.abs(div[:N][active][~near]).max()),
                             force=wall + force,
                             wall_speed=abs(v_new) + float(np.linalg.norm(shape, axis=1).max()),
                             seconds=sum(P.seconds.values())))
        return v_new, -rho * d @ phi_b, wall, wall_x, residual


def install(batch, phases: list) -> list:
    """``phases`` (Batch._phases') with eq. 9's pressure, factor, solve and projection replaced
    by the SBP projection (no factor phase; the others' names in the same order): of the first
    pressure phase only eq. 9's right side (the divergence before, recorded) and the solvable
    mask are kept, of the projection only u**'s ghosts. What the dropped launches wrote the
    host action writes: u**, P, D u**, the body's velocity, added mass and wall force (y and
    x), the solve's residual."""
    if batch.bodies.presence.contour.shape[1] == 0:
        raise SceneError("method.pressure_rows = \"sbp\" is a treatment beside a body: the "
                         "scene has no [bell] or [body]")
    names = [name for name, _ in phases]
    first, last = names.index("pressure"), names.index("projection")
    pressure = phases[first][1]
    ghosts = phases[last][1][-2]                 # ghost_vectors(u**), before eq. 7's divergence
    batch.sbp = SbpProjection(batch)
    return (phases[:first] + [("pressure", [pressure[0], pressure[-1]]),
                              ("solve", [batch.sbp]), ("pressure", []),
                              ("projection", [ghosts])] + phases[last + 1:])
