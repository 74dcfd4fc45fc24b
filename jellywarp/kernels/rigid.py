"""Warp kernels of a rigid body's motion (a [body] scene, jellywarp.rigid): its velocity each
step, prescribed by its motion table or free under the water's force and its weight.
Everything else a rigid body does (placement, wall flux and pressure, the viscous pairs, the
move, the particles, the record) is the bell's coupling, kernels/bell*.py. Conventions:
kernels/bell.py."""

import warp as wp

from .bell import Body, BodyParams
from .fluid import flag
from .layout import (ACC_FORCE_A, ACC_FORCE_B, ACC_VISCOUS_Y, BODY_MODULE, FAULT_ADDED_MASS,
                     RUNNING, ZERO)
from .structs import Progress


@wp.struct
class Motion:
    """Each creature's rigid motion along y (one entry per creature)."""

    velocity: wp.array2d(dtype=wp.float64)   # (B, L) prescribed V over step k [m/s]
    prescribed: wp.array(dtype=wp.int32)     # 1: V from the table; 0: free
    gravity: wp.array(dtype=wp.float64)      # g_y, the weight's acceleration [m/s^2]


@wp.kernel(module=BODY_MODULE)
def rigid_body_velocity(acc: wp.array2d(dtype=wp.float64), body: Body, motion: Motion,
                        params: BodyParams, progress: Progress):
    """The rigid body's velocity over this step [m/s] (the pressure is taken at it).

    Prescribed: V = the table's row for the step (the last row past its end). Free: the bell's
    implicit drive (sec. 4, implicit_body_velocity) with the weight m g added:
    V = (m V_n / dt + F_a + F_v + m g) / (m / dt - F_b), m = density ratio x rho x area, F_v
    the viscous pairs' force when they act (method.wall_viscosity = "pairs" or
    "extrapolated"); the water's pressure carries the buoyancy itself. Either way the added
    mass -dt F_b must be positive and force_wall is the pressure force F_a + V F_b [N/m] at
    that V."""
    b = wp.tid()
    status = progress.status
    if status[b] != RUNNING:
        return
    m = body.mass[b]
    h = progress.dt[b]
    f_a = acc[b, ACC_FORCE_A]
    f_b = acc[b, ACC_FORCE_B]
    added = -h * f_b
    if not added > ZERO:
        flag(progress.fault, progress.fault_value, b, FAULT_ADDED_MASS, added)
    if motion.prescribed[b] == 1:
        last = motion.velocity.shape[1] - 1
        v_new = motion.velocity[b, wp.min(progress.step[b], last)]
    else:
        drive = f_a + m * motion.gravity[b]
        if params.viscous_pairs >= 1:
            drive = drive + acc[b, ACC_VISCOUS_Y]
        v_new = (m * body.v[b] / h + drive) / (m / h - f_b)
    body.added_mass[b] = added
    body.v_implicit[b] = v_new
    body.v_pressure[b] = v_new
    body.force_wall[b] = f_a + v_new * f_b
