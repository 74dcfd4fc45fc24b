"""The y-momentum of the water and a body, phase by phase (issue "a near-body coupling that
converges", item 4): in a box periodic both ways nothing outside acts on them, so what the
water gains and what the body gains must sum to zero. One step is run phase by phase
(batch.phases) and each phase's share is read:

    predictor   the viscous predictor, on the water (pairwise, so zero to round-off)
    pressure    the projection on the water, and the implicit pressure force on the body
    remap       the remap, on the nodes that are water before and after it
    switching   what the nodes entering or leaving the water (the body's moving cover) take in
                or out with them

Under method.pressure_rows = "sbp" the water is also counted in the SBP projection's own
volumes V_i (jellywarp.sbp: the quadrature its projection conserves momentum in, their sum the
water's exact area), rho sum_i V_i u_i, each step in that step's volumes: ``volume_totals``,
the predictor's and the projection's shares in the step's volumes and ``transport`` (the remap
and the switching nodes together: the next step's count of u less this one's of u**).

Used by `jellywarp report coupling` and tools/momentum_budget.py."""

import numpy as np

SHARES = ("predictor", "pressure_water", "pressure_body", "remap", "switching")


def step_reading(batch, readers: dict) -> None:
    """One step of ``batch``, its phases in order, ``readers[name]()`` called after the last
    phase of that name."""
    names = [name for name, _ in batch.phases]
    last = {name: k for k, name in enumerate(names)}
    for k, (name, actions) in enumerate(batch.phases):
        for action in actions:
            action()
        if last[name] == k and name in readers:
            readers[name]()
    batch.steps_taken += 1


class MomentumBudget:
    """Creature 0's y-momentum [kg m/s per m depth] step by step: each phase's share, the
    water's and the body's (mass times velocity). A penalized body (no inactive nodes) is the
    water it covers: its momentum is in the water's, and ``body()`` only reads it."""

    def __init__(self, batch):
        self.batch = batch
        self.rho_area = batch.model.rho * float(batch.model.cell_area)
        self.mass = float(batch.bodies.body.mass.numpy()[0])
        self.in_water = getattr(batch.bodies, "in_water", False)
        self.totals = dict.fromkeys(SHARES, 0.0)
        self.sbp = getattr(batch, "sbp", None)
        self.volume_totals = dict(predictor=0.0, pressure_water=0.0, pressure_body=0.0,
                                  transport=0.0)
        self.volume_start = None         # water plus body at the first step, in its volumes
        self.volume_drift = 0.0          # the latest step's, from the state at its start
        self._last_projected = None      # the last step's u** in its volumes

    def active(self):
        """The water nodes (B, N): every node for a penalized body."""
        bodies = self.batch.bodies
        if self.in_water:
            return np.ones((self.batch.B, self.batch.N), dtype=np.int32)
        return bodies.active.numpy().copy()

    def active_next(self):
        if self.in_water:
            return self.active()
        return self.batch.bodies.active_next.numpy().copy()

    def water(self, u, active) -> float:
        n = self.batch.N
        return self.rho_area * float((u[0, :n, 1] * active[0]).sum())

    def body(self) -> float:
        """The body's momentum m V (for a penalized body, its mass the covered water's)."""
        mass = float(self.batch.bodies.body.mass.numpy()[0]) if self.in_water else self.mass
        return mass * float(self.batch.bodies.body.v.numpy()[0])

    def total(self) -> float:
        """Water plus body, from the state."""
        u = self.batch.state.u.numpy()
        return self.water(u, self.active()) + (0.0 if self.in_water else self.body())

    def step(self) -> dict:
        """One step; returns this step's shares (also added to ``totals``)."""
        b, seen = self.batch, {}
        work = b.work
        before = self.active()
        p_body0 = 0.0 if self.in_water else self.body()
        u_start = b.state.u.numpy().copy()
        u0 = self.water(u_start, before)

        def after_predictor():
            seen["u_star_field"] = work.u_star.numpy().copy()
            seen["u_star"] = self.water(seen["u_star_field"], before)

        def after_solve():     # the SBP projection's volumes for this step's placement
            volumes = self.sbp.last[0].g.V
            rho, mask = b.model.rho, before[0] == 1
            count = [rho * float(volumes @ field[mask]) for field in
                     (u_start[0, :b.N, 1], seen["u_star_field"][0, :b.N, 1],
                      work.u_proj.numpy()[0, :b.N, 1])]
            if self._last_projected is None:
                self.volume_start = count[0] + p_body0
            else:
                self.volume_totals["transport"] += count[0] - self._last_projected
            self.volume_drift = count[0] + p_body0 - self.volume_start
            self.volume_totals["predictor"] += count[1] - count[0]
            self.volume_totals["pressure_water"] += count[2] - count[1]
            self._last_projected = count[2]

        def after_projection():
            seen["u_proj"] = work.u_proj.numpy().copy()

        def after_remap():   # the diagnostics commit u_next and active_next into the state
            seen["after"] = self.active_next()
            seen["u_next"] = work.u_next.numpy().copy()
            seen["p_body"] = 0.0 if self.in_water else self.body()

        readers = dict(predictor=after_predictor, projection=after_projection, remap=after_remap)
        if self.sbp is not None:
            readers["solve"] = after_solve
        step_reading(b, readers)
        if self.sbp is not None:
            self.volume_totals["pressure_body"] += seen["p_body"] - p_body0
        u_proj, after, u_next = seen["u_proj"], seen["after"], seen["u_next"]
        both = before * after
        w = self.water
        shares = dict(
            predictor=seen["u_star"] - u0,
            pressure_water=w(u_proj, before) - seen["u_star"],
            pressure_body=seen["p_body"] - p_body0,
            remap=w(u_next, both) - w(u_proj, both),
            switching=(w(u_next, after) - w(u_next, both)) - (w(u_proj, before)
                                                              - w(u_proj, both)))
        for k, v in shares.items():
            self.totals[k] += v
        return shares
