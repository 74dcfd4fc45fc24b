"""Bodies in the water: the interface through which a kind of body takes part in the step
(docs/design.md, "Adding a body").

A kind of body is one class holding its own device arrays for the whole batch. It never
re-implements the step's order: for each phase it takes part in it returns the launches it
adds (a list of actions from ``batch.kernel(...)``), and it exposes what the water needs
through named fields (empty arrays when there is no body):

    presence         kernels.structs.Presence now: the pairs it cuts, the water nodes, the
                     node distances to it, its contour (the operators and eq. 9 read it)
    presence_next    the same after this step's move (the remap and the record read it)
    values           (V, nnz) eq. 9's values: one set per creature (its cut pairs and
                     identity rows), or V = 1 shared by the batch
    v_pressure       (B,) the body velocity P_b is taken at (P = P_a + V P_b)

and the sizes the step allocates for it: ``rhs_count`` right sides of eq. 9 per creature (1
+ one per implicit degree of freedom), ``samples`` wall samples appended to the moved
particles, ``record_fields`` columns appended to the step's record. Its state (what a creature
needs to go on) is ``state_arrays()``, by name.

:class:`WaterOnly` is the empty kind (a fluid-only batch); jellywarp.bodies.bell the bell,
jellywarp.bodies.rigid a rigid body (the bell's coupling, its own velocity).
"""

import warp as wp

from jellywarp.errors import SceneError
from jellywarp.kernels.structs import Presence


def empty_presence(creatures: int, device) -> Presence:
    """What the water sees where there is no body: nothing cut, every node water."""
    presence = Presence()
    presence.cut = wp.zeros((0, 0, 0), dtype=wp.uint8, device=device)
    presence.active = wp.zeros((0, 0), dtype=wp.int32, device=device)
    presence.distance = wp.zeros((0, 0), dtype=wp.float64, device=device)
    presence.contour = wp.zeros((creatures, 0), dtype=wp.vec2d, device=device)
    presence.near_within = 0.0
    return presence


class WaterOnly:
    """No body: every hook adds nothing, every field is empty; eq. 9's values never change."""

    rhs_count = 1
    samples = 0
    record_fields = 0
    values_change = False   # factored once per run

    def __init__(self, batch):
        self.presence = self.presence_next = empty_presence(batch.B, batch.device)
        self.v_pressure = wp.zeros(0, dtype=wp.float64, device=batch.device)
        # the model's uncut matrix, one value set shared by the batch (V = 1)
        self.values = wp.array(batch.model.pattern.canonical[None], dtype=wp.float64,
                               device=batch.device)

    def state_arrays(self) -> dict:
        return {}

    def band_nodes(self, batch):
        raise SceneError("solver.name = \"umfpack_schur\" factors the far field of a body's "
                         "eq. 9 once: a scene without a [bell] has no band (use \"umfpack\")")

    def initial(self, batch) -> list:
        return []

    placement = predictor = pressure_sources = pressure_forces = move_body = initial
    move_particles = classify_next = after_remap = record = projection = rest_positions = initial
