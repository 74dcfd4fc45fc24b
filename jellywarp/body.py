"""The bodies of a batch on the device (paper sec. 4; DESIGN.md, step 8): each creature's body
(where it is and how it moves, ``kernels.bell.Body``) and this step's wall elements against the
nodes (``kernels.bell.Wall``). The kernels that use them are in ``kernels/bell.py``; the step
that launches them, in ``jellywarp.batch``."""

import numpy as np
import warp as wp

from jellywarp.kernels import bell as KB

STENCIL_WIDTH = 48   # most nodes a wall element's interpolation stencil holds


def body_state(creatures: list, rho: float, device) -> "KB.Body":
    """The bodies of ``creatures`` (batch.Creature, each with a stroke) at t = 0: at their
    origin, moving at v0, their mass their area at the first row of their stroke times rho."""
    n = len(creatures)
    f64 = dict(dtype=wp.float64, device=device)
    i32 = dict(dtype=wp.int32, device=device)
    flags = lambda name: wp.array(np.array([getattr(c, name) for c in creatures],
                                           dtype=np.int32), **i32)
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
    return wall
