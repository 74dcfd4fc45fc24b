"""The bell as a body of the step (paper sec. 4 and 6): its prescribed stroke, its place and
velocity, the nodes and pairs it takes out of the water, its wall elements (the flux and the
pressure force of the implicit coupling, or the eqs. 10-12 force), the particles reflected off
it, its wall samples for the remap and its record (docs/design.md, "Adding a body").

Everything here is launched over the whole batch; the kernels are in kernels/bell.py (the
placement), kernels/bell_coupling.py and kernels/bell_move.py."""

import numpy as np
import warp as wp

from jellywarp import stroke as strokes
from jellywarp.errors import SceneError
from jellywarp.kernels import bell as KB
from jellywarp.kernels import bell_coupling as KC
from jellywarp.kernels import bell_move as KM
from jellywarp.kernels import fluid as K
from jellywarp.kernels import wall_fit as KF
from jellywarp.kernels import wall_viscosity as KV
from jellywarp.kernels.layout import NUM_BODY_FIELDS
from jellywarp.kernels.structs import Presence

STENCIL_WIDTH = 48   # most nodes a wall element's interpolation stencil holds


def body_state(creatures: list, rho: float, device) -> "KB.Body":
    """The bodies of ``creatures`` (batch.Creature, each with a stroke) at t = 0: at their
    origin, moving at v0, their mass their area at the first row of their stroke times rho."""
    n = len(creatures)
    f64 = dict(dtype=wp.float64, device=device)
    flags = lambda name: wp.array(np.array([getattr(c, name) for c in creatures],
                                           dtype=np.int32), dtype=wp.int32, device=device)
    body = KB.Body()
    body.origin = wp.array(np.array([c.origin for c in creatures], dtype=np.float64),
                           dtype=wp.vec2d, device=device)
    body.y = wp.zeros(n, **f64)
    body.v = wp.array(np.array([c.v0 for c in creatures], dtype=np.float64), **f64)
    body.shift = wp.zeros(n, **f64)
    body.mass = wp.array(np.array([rho * c.stroke.area for c in creatures]), **f64)
    body.follow = flags("follow")
    body.paper_drive = flags("paper_drive")
    body.reaction = flags("reaction")
    body.sound_speed = wp.array(np.array([c.sound_speed for c in creatures], dtype=np.float64),
                                **f64)
    body.v_implicit = wp.zeros(n, **f64)
    body.v_pressure = wp.zeros(n, **f64)
    body.added_mass = wp.zeros(n, **f64)
    body.force_wall = wp.zeros(n, **f64)
    return body


def wall_state(creatures: int, capacity: int, device) -> "KB.Wall":
    """Room for ``capacity`` wall elements per creature and their stencils."""
    shape = (creatures, capacity)
    wall = KB.Wall()
    wall.index = wp.zeros(shape + (STENCIL_WIDTH,), dtype=wp.int32, device=device)
    wall.psi = wp.zeros(shape + (STENCIL_WIDTH,), dtype=wp.float64, device=device)
    wall.psi_force = wp.zeros(shape + (STENCIL_WIDTH,), dtype=wp.float64, device=device)
    wall.count = wp.zeros(shape, dtype=wp.int32, device=device)
    wall.p_a = wp.zeros(shape, dtype=wp.float64, device=device)
    wall.p_b = wp.zeros(shape, dtype=wp.float64, device=device)
    wall.offset = wp.zeros(shape, dtype=wp.float64, device=device)
    wall.dpdn_a = wp.zeros(shape, dtype=wp.float64, device=device)
    wall.dpdn_b = wp.zeros(shape, dtype=wp.float64, device=device)
    return wall


def fit_state(creatures: int, nodes: int, device) -> "KF.WallFit":
    """Room for method.pressure_rows = fit's fits at ``nodes`` nodes (0: the option off)."""
    fit = KF.WallFit()
    fit.m = wp.zeros((creatures, nodes, KF.PACKED), dtype=wp.float64, device=device)
    fit.row = wp.zeros((creatures, nodes), dtype=wp.int32, device=device)
    fit.wall_a = wp.zeros((creatures, nodes, KF.FIT), dtype=wp.float64, device=device)
    fit.wall_b = wp.zeros((creatures, nodes, KF.FIT), dtype=wp.float64, device=device)
    fit.grad_u = wp.zeros((creatures, nodes, 4), dtype=wp.float64, device=device)
    return fit


class Bells:
    """The bells of a batch, one per creature (each with its own stroke table)."""

    rhs_count = 2            # P_a and P_b: the implicit body velocity is one more unknown
    record_fields = NUM_BODY_FIELDS
    values_change = True     # eq. 9's values follow the body: factored every step

    def __init__(self, batch):
        m, dev, B, N = batch.model, batch.device, batch.B, batch.N
        vec = dict(dtype=wp.vec2d, device=dev)
        f64 = dict(dtype=wp.float64, device=dev)
        i32 = dict(dtype=wp.int32, device=dev)
        self.tables = [c.stroke for c in batch.creatures]
        self.stroke = strokes.upload(self.tables, dev)
        self.mw = max(t.wall_x.shape[1] for t in self.tables)   # wall elements per creature
        self.samples = self.mw
        self.contour_nodes = self.tables[0].contour.shape[1]
        method = batch.scene.method
        self.margin = method.inactive_band * m.h   # nodes this close are inactive
        # a node farther than this from the contour has no pair through it nor to a margin node
        self.reach = m.re_largest * 1.01 + self.margin
        self.near_within = m.remap_radius * 1.01 + self.margin
        self.cutoff = max(self.reach, self.near_within)   # exact node distances within it
        self.body = body_state(batch.creatures, m.rho, dev)
        self.any_reaction = any(c.reaction for c in batch.creatures)
        self.slip_wall = int(method.body_wall == "slip")
        self.v_pressure = self.body.v_pressure
        self.wall = wall_state(B, self.mw, dev)
        self.active = wp.zeros((B, N), **i32)
        self.active_next = wp.zeros((B, N), **i32)
        self.distance = wp.zeros((B, N), **f64)
        self.distance_next = wp.zeros((B, N), **f64)
        self.cut = wp.zeros((B, N, m.width), dtype=wp.uint8, device=dev)
        self.contour = wp.zeros((B, self.contour_nodes), **vec)
        self.contour_next = wp.zeros((B, self.contour_nodes), **vec)
        self.box = wp.zeros((B, 2), **vec)
        self.box_next = wp.zeros((B, 2), **vec)
        self.values = wp.zeros((B, m.pattern.nnz), **f64)
        self.params = KB.BodyParams()
        p = self.params
        p.re_base, p.slip_wall = float(m.re_base), self.slip_wall
        p.wall_pressure = ("shepard", "linear", "neumann").index(method.wall_interpolation)
        p.h, p.rho, p.cell_area = m.h, m.rho, m.cell_area
        p.reach, p.margin, p.cutoff = self.reach, self.margin, self.cutoff
        p.sample_offset = 1e-6 * m.h
        p.viscous_pairs = ("remap", "pairs", "extrapolated").index(method.wall_viscosity)
        p.nu = float(m.nu)
        p.hydrostatic = m.hydrostatic
        p.body_force = m.force
        p.reflecting = int(method.projection == "reflect" and self.body_is_free(batch))
        self.fit_rows = method.pressure_rows == "fit"
        self.fit = fit_state(B, N if self.fit_rows else 0, dev)
        self.presence = self._presence(self.active, self.distance, self.contour)
        self.presence_next = self._presence(self.active_next, self.distance_next,
                                            self.contour_next)

    @staticmethod
    def body_is_free(batch) -> bool:
        """A bell's velocity is always free (its translation); a rigid body's when not
        prescribed."""
        return all(c.motion is None or not c.motion.prescribed for c in batch.creatures)

    def band_nodes(self, batch, chunk: int = 32) -> np.ndarray:
        """The nodes (N,) bool whose rows of eq. 9 any creature's body can change in the run:
        those inside or within ``cutoff`` + 2 h of a contour of its stroke table placed at its
        origin (a node farther keeps all its pairs and stays water, so its row is the uncut
        matrix's). The grid follows the body by whole rows, so the body's y in the grid stays
        within (-h, h): one h for it, one h of margin. Classified by ``classify_nodes`` with the
        inactive margin set to that distance; needs bell.follow = true (else the band moves)."""
        creatures = batch.creatures
        if not all(c.follow for c in creatures):
            raise SceneError("solver.name = \"umfpack_schur\" needs bell.follow = true: the far "
                             "field of eq. 9 is fixed only while the grid follows the bell")
        m, dev = batch.model, batch.device
        reach = self.cutoff + 2.0 * m.h
        band = np.zeros(batch.N, dtype=bool)
        for table, c in zip(self.tables, creatures):
            for start in range(0, table.rows, chunk):
                rows = table.contour[start: start + chunk] + np.asarray(c.origin)
                box = np.stack([rows.min(axis=1), rows.max(axis=1)], axis=1)
                active = wp.zeros((len(rows), batch.N), dtype=wp.int32, device=dev)
                distance = wp.zeros((len(rows), batch.N), dtype=wp.float64, device=dev)
                wp.launch(KB.classify_nodes, (len(rows), batch.N),
                          [m.x, wp.array(rows, dtype=wp.vec2d, device=dev),
                           wp.array(box, dtype=wp.vec2d, device=dev), reach, reach,
                           wp.zeros(len(rows), dtype=wp.int32, device=dev), active, distance],
                          device=dev)
                band |= (active.numpy() == 0).any(axis=0)
        return band

    def _presence(self, active, distance, contour) -> Presence:
        presence = Presence()
        presence.cut, presence.active, presence.distance = self.cut, active, distance
        presence.contour, presence.near_within = contour, self.near_within
        return presence

    def state_arrays(self) -> dict:
        """What a creature's bell needs to go on, by checkpoint name."""
        return dict(active=self.active, distance=self.distance, body_y=self.body.y,
                    body_v=self.body.v, body_shift=self.body.shift)

    # ---------------------------------------------------------------------------- the phases
    def _place(self, batch, ahead: int, contour, box):
        """The contour at the step + ``ahead`` (0: now, 1: after the move) and its box."""
        s = batch.state
        return batch.kernel(KB.place_contour, (batch.B, self.contour_nodes),
                            [self.stroke, s.step_count, ahead, self.body, s.status, contour, box])

    def _classify(self, batch, contour, box, active, distance):
        """The nodes' classification (water or not, distance) against ``contour``."""
        return batch.kernel(KB.classify_nodes, (batch.B, batch.N),
                            [batch.model.x, contour, box, self.margin, self.cutoff,
                             batch.state.status, active, distance])

    def initial(self, batch) -> list:
        """Where each body is at t = 0: its contour, its nodes and their distance to it."""
        return [self._place(batch, 0, self.contour, self.box),
                self._classify(batch, self.contour, self.box, self.active, self.distance)]

    def placement(self, batch) -> list:
        """The contour now, the neighbour pairs it cuts, its wall stencils, and eq. 9's values
        in their fixed pattern."""
        m, B, N, s = batch.model, batch.B, batch.N, batch.state
        return [self._place(batch, 0, self.contour, self.box),
                batch.kernel(KB.cut_pairs, (B, N),
                             [m.x, m.nbr, m.count, self.contour, self.reach, self.distance,
                              self.active, s.status, self.cut]),
                batch.kernel(KB.wall_stencil, (B, self.mw),
                             [m.node_hash.id, m.grid_points, m.x, self.presence, self.stroke,
                              self.body, self.params, batch.counters, self.wall]),
                batch.kernel(K.pressure_matrix, (B, N),
                             [batch.grid, self.presence, m.pattern_struct(), s.status,
                              self.values])] + self._fits(batch)

    def _fits(self, batch) -> list:
        """With method.pressure_rows = fit: the fits beside the wall, and eq. 9's rows of the
        nodes with a cut pair replaced by their Laplacians (kernels/wall_fit.py)."""
        if not self.fit_rows:
            return []
        m, B, N, f = batch.model, batch.B, batch.N, self.fit
        return [batch.zero(f.m), batch.zero(f.row),
                batch.kernel(KF.fit_wall_moments, (B, self.mw),
                             [self.wall, self.stroke, self.body, self.params, m.x, m.re,
                              batch.counters, f]),
                batch.kernel(KF.fit_invert, (B, N),
                             [batch.grid, self.presence, self.params, batch.counters, f]),
                batch.kernel(KF.fit_matrix, (B, N),
                             [batch.grid, self.presence, m.pattern_struct(), self.params, f,
                              batch.state.status, self.values])]

    def predictor(self, batch) -> list:
        """The viscous term of eq. 5's water-body pairs: measured as the body's viscous force,
        and given to the water's u* too with method.wall_viscosity = "pairs" or
        "extrapolated"."""
        s, w = batch.state, batch.work
        return [batch.kernel(KV.wall_viscous, (batch.B, batch.N),
                             [batch.grid, self.presence, s.u, self.body, self.stroke,
                              self.params, batch.counters, w.u_star, w.acc])]

    def pressure_sources(self, batch) -> list:
        """The wall flux into eq. 9's right sides: P_a's (the deformation) and P_b's (a unit
        body velocity)."""
        w, m, f = batch.work, batch.model, self.fit
        if self.fit_rows:   # the wall's Neumann data through the fits, no flux
            return [batch.zero(w.rhs_b), batch.zero(f.wall_a), batch.zero(f.wall_b),
                    batch.kernel(KF.fit_divergence, (batch.B, batch.N),
                                 [batch.grid, self.presence, self.params, batch.counters, f,
                                  w.u_star, w.div_before, w.rhs_a]),
                    batch.kernel(KF.fit_source, (batch.B, self.mw),
                                 [self.wall, self.stroke, self.body, self.params, m.x, m.re,
                                  batch.counters, f, w.u_star, w.rhs_a, w.rhs_b])]
        return [batch.zero(w.rhs_b),
                batch.kernel(KC.wall_source, (batch.B, self.mw),
                             [self.wall, w.u_star, self.stroke, self.body, self.params,
                              batch.counters,
                              w.rhs_a, w.rhs_b])]

    def pressure_forces(self, batch) -> list:
        """The wall pressure force of P_a and P_b (or the water's reaction), the implicit body
        velocity it gives, and the wall pressure's x force at that velocity."""
        B, N, s, w = batch.B, batch.N, batch.state, batch.work
        if self.fit_rows:
            out = [batch.kernel(KF.fit_wall_pressure, (B, self.mw),
                                [batch.grid, self.presence, self.wall, self.fit, w.sol_a,
                                 w.sol_b, self.stroke, self.body, self.params, batch.counters,
                                 w.acc])]
        else:
            out = [batch.kernel(KC.wall_pressure_force, (B, self.mw),
                                [self.wall, w.sol_a, w.sol_b, self.stroke, s.step_count,
                                 self.body, self.params, s.status, w.acc])]
        if self.any_reaction:
            out.append(batch.kernel(KC.reaction_force, (B, N),
                                    [batch.grid, self.presence, w.sol_a, w.sol_b, self.params,
                                     self.body, s.status, w.acc]))
        out.append(self._velocity(batch))
        out.append(batch.kernel(KC.wall_pressure_x, (B, self.mw),
                                [self.wall, self.stroke, s.step_count, self.body, s.status,
                                 w.acc]))
        return out

    def projection(self, batch) -> list:
        """With method.wall_gradient = closed, the wall's share of eq. 4 in u**; with
        method.pressure_rows = fit, eq. 8 at the fit rows from the pressure's fits."""
        m, w = batch.model, batch.work
        if self.fit_rows:
            return [batch.kernel(KF.fit_projection, (batch.B, batch.N),
                                 [batch.grid, self.presence, self.params, batch.counters,
                                  self.fit, w.p_next, self.body, w.u_star, w.u_proj])]
        if batch.scene.method.wall_gradient != "closed":
            return []
        return [batch.kernel(KC.wall_gradient, (batch.B, self.mw),
                             [self.wall, w.p_next, self.stroke, self.params, m.x,
                              batch.counters, w.u_proj])]

    def _velocity(self, batch):
        """The body's velocity over the step: the bell's implicit drive."""
        s, w = batch.state, batch.work
        return batch.kernel(KC.implicit_body_velocity, batch.B,
                            [w.acc, self.body, self.params, w.dt, s.status, s.fault,
                             s.fault_value])

    def rest_positions(self, batch) -> list:
        """method.remap = mls2_increment: the samples at rest, before the body moves."""
        m, B, N, G, w = batch.model, batch.B, batch.N, batch.G, batch.work
        return [batch.kernel(KM.rest_positions, (B, w.samples),
                             [m.x, self.active, self.stroke, self.body, N + G, self.params,
                              batch.counters, w.x_rest])]

    def move_body(self, batch) -> list:
        """The eqs. 10-12 force on the wall elements, and the body's move."""
        m, B, s, w = batch.model, batch.B, batch.state, batch.work
        return [batch.kernel(KC.paper_wall_force, (B, self.mw),
                             [self.wall, m.x, w.u_proj, w.p_next, self.stroke, self.body,
                              self.params, batch.counters, w.acc]),
                batch.kernel(KC.move_body, B, [w.acc, self.body, self.params,
                                               batch.counters])]

    def move_particles(self, batch) -> list:
        """The moved particles under the body hidden, the contour after the move, the
        particles reflected off it, its wall samples after the real particles."""
        B, N, G, s, w = batch.B, batch.N, batch.G, batch.state, batch.work
        return [batch.kernel(KM.hide_inactive, (B, N), [self.active, s.status, w.x_moved]),
                self._place(batch, 1, self.contour_next, self.box_next),
                batch.kernel(KM.reflect_off_contour, (B, N),
                             [w.x_moved, w.u_moved, self.contour_next, self.box_next,
                              self.stroke, s.step_count, self.body, s.status, w.acc]),
                batch.kernel(KM.wall_samples, (B, self.mw),
                             [self.stroke, self.body, N + G, self.params, batch.counters,
                              w.x_moved, w.u_moved])]

    def classify_next(self, batch) -> list:
        """The nodes at the body's new place."""
        return [self._classify(batch, self.contour_next, self.box_next, self.active_next,
                               self.distance_next)]

    def after_remap(self, batch) -> list:
        """The nodes under the body move with it; the particles that ended inside it counted."""
        s, w = batch.state, batch.work
        B, N = batch.B, batch.N
        return [batch.kernel(KM.set_inactive_velocity, (B, N),
                             [self.active_next, self.body, s.status, w.u_next]),
                batch.kernel(KM.count_inside, (B, N),
                             [w.x_moved, self.contour_next, self.box_next, s.status, w.acc])]

    def record(self, batch) -> list:
        """The body's record and checks; its classification becomes the state (moved with the
        grid when it follows the body)."""
        m, B, N, s, w = batch.model, batch.B, batch.N, batch.state, batch.work
        return [batch.kernel(KM.record_body, B,
                             [w.acc, self.stroke, self.body, self.params, batch.counters, s.sums,
                              w.rows, w.history]),
                batch.kernel(KM.commit_body, (B, N),
                             [self.presence_next, w.rows, m.grid.nx, m.x, self.box_next,
                              self.params, s.status, self.presence])]

    # ---------------------------------------------------------------------------- read-back
    def grid_shift(self, b: int) -> float:
        """How far creature b's grid has followed its body along y [m]."""
        return float(self.body.shift.numpy()[b])

    def world_contour(self, b: int, step: int, origin) -> np.ndarray:
        """Creature b's contour in the world [m] at its step."""
        table = self.tables[b]
        y = float(self.body.y.numpy()[b]) + self.grid_shift(b)
        return table.contour[step % table.rows] + origin + np.array([0.0, y])
