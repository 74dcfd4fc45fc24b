"""A rigid body by penalization (``method.coupling = "penalization"``): the water fills the
whole box, and after each step the water the body covers (its smooth fraction chi) is made to
move with it. Nothing is cut and no node switches on or off, so eq. 9 is the uncut matrix,
factored once per run, and every operator is the interior one; the body's velocity is the
covered water's momentum over its mass, so water plus body conserve momentum by construction
(kernels/penalization.py has the equations and the literature).

A body of this kind is rigid (a one-row stroke table) and moves along y, free and neutrally
buoyant (its mass the water it covers), or prescribed (``Creature.motion``, jellywarp.rigid:
its velocity over each step). docs/design.md, "Adding a body".
"""

import numpy as np
import warp as wp

from jellywarp.bodies import empty_presence
from jellywarp.bodies.bell import body_state
from jellywarp.kernels import penalization as KP
from jellywarp.kernels.layout import NUM_BODY_FIELDS


class PenalizedBodies:
    """Rigid bodies held by penalization, one per creature."""

    in_water = True          # its momentum is the covered water's (reports.momentum)
    rhs_count = 1
    samples = 0
    record_fields = NUM_BODY_FIELDS
    values_change = False   # the uncut matrix: factored once per run

    def __init__(self, batch):
        m, dev, B, N = batch.model, batch.device, batch.B, batch.N
        tables = [c.stroke for c in batch.creatures]
        if any(t.rows != 1 for t in tables):
            raise ValueError("method.coupling = penalization holds rigid bodies only (a "
                             "one-row stroke); a deforming bell needs method.coupling = cut")
        if any(c.follow for c in batch.creatures):
            raise ValueError("method.coupling = penalization: the grid cannot follow the body "
                             "(body.follow = false)")
        shape = tables[0].contour[0]
        if any(t.contour[0].shape != shape.shape or np.any(t.contour[0] != shape)
               for t in tables):
            raise ValueError("method.coupling = penalization: the bodies of a batch share "
                             "one shape")
        self.tables = tables
        self.shape = wp.array(shape, dtype=wp.vec2d, device=dev)
        self.box_lo = wp.vec2d(*shape.min(axis=0))
        self.box_hi = wp.vec2d(*shape.max(axis=0))
        self.eps = float(batch.scene.method.body_smoothing) * m.h
        self.node_mass = float(m.rho * m.cell_area)
        self.body = body_state(batch.creatures, m.rho, dev)
        steps = max(c.steps for c in batch.creatures)
        table = np.zeros((B, steps + 3))   # flag, then the velocity over step 0, 1, ...
        for b, c in enumerate(batch.creatures):
            motion = c.motion
            if motion is not None and not motion.prescribed and (
                    motion.density_ratio != 1.0 or motion.gravity != 0.0):
                raise ValueError("method.coupling = penalization: a free body is neutrally "
                                 "buoyant (body.density_ratio = 1) without gravity")
            if motion is not None and motion.prescribed:
                v = np.asarray(motion.velocity, dtype=np.float64)
                if len(v) < c.steps:
                    raise ValueError("a prescribed velocity needs one value a step")
                table[b, 0], table[b, 1:c.steps + 1] = 1.0, v[:c.steps]
                table[b, c.steps + 1:] = v[c.steps - 1]
        self.prescribed = wp.array(table, dtype=wp.float64, device=dev)
        start = np.where(table[:, 0] != 0.0, table[:, 1], [c.v0 for c in batch.creatures])
        self.body.v.assign(start)                     # the velocity over step 0
        self.active = wp.array(np.ones((B, N), dtype=np.int32), dtype=wp.int32, device=dev)
        self.chi = wp.zeros((B, N), dtype=wp.float64, device=dev)
        self.sums = wp.zeros((B, 3), dtype=wp.float64, device=dev)
        wp.copy(self.body.v_implicit, self.body.v)   # the covered water starts with the body
        self.presence = self.presence_next = empty_presence(B, dev)
        self.v_pressure = wp.zeros(0, dtype=wp.float64, device=dev)
        self.values = wp.array(m.pattern.canonical[None], dtype=wp.float64, device=dev)

    def state_arrays(self) -> dict:
        return dict(body_y=self.body.y, body_v=self.body.v)

    def _fraction(self, batch):
        """chi at the body's present place."""
        return batch.kernel(KP.body_fraction, (batch.B, batch.N),
                            [batch.model.x, self.shape, self.body, self.box_lo, self.box_hi,
                             self.eps, batch.state.status, self.chi])

    def _rigid(self, batch, u) -> list:
        """chi at the body's place, its velocity from the covered momentum (or prescribed),
        and the covered water made rigid."""
        B, N, s = batch.B, batch.N, batch.state
        return [self._fraction(batch),
                batch.kernel(KP.covered_momentum, (B, N),
                             [self.chi, u, self.node_mass, s.status, self.sums]),
                batch.kernel(KP.rigid_velocity, B,
                             [self.sums, self.prescribed, batch.counters, self.body]),
                batch.kernel(KP.penalize, (B, N),
                             [self.chi, self.body, self.node_mass, s.status, u, self.sums])]

    def initial(self, batch) -> list:
        """The body at t = 0, the water it covers moving with it."""
        B, N, s = batch.B, batch.N, batch.state
        return [self._fraction(batch),
                batch.kernel(KP.penalize, (B, N),
                             [self.chi, self.body, self.node_mass, s.status, s.u, self.sums]),
                self.sums.zero_]

    def placement(self, batch) -> list:
        return []

    predictor = pressure_sources = pressure_forces = move_body = move_particles = placement
    classify_next = projection = rest_positions = placement

    def after_remap(self, batch) -> list:
        """The body moves on by dt V (with the water it covered), then holds the remapped water
        it covers now."""
        return [batch.kernel(KP.advance_body, batch.B, [batch.counters, self.body])] + \
            self._rigid(batch, batch.work.u_next)

    def record(self, batch) -> list:
        return [batch.kernel(KP.record_penalized, batch.B,
                             [self.sums, batch.counters, self.body, batch.work.history])]

    # ---------------------------------------------------------------------------- read-back
    def grid_shift(self, b: int) -> float:
        return 0.0

    def world_contour(self, b: int, step: int, origin) -> np.ndarray:
        """Creature b's contour in the world [m]."""
        y = float(self.body.y.numpy()[b])
        return self.tables[b].contour[0] + origin + np.array([0.0, y])
