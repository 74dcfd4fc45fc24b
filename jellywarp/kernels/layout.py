"""What the kernels and the host agree on: the Warp modules the kernels compile into, the
float64 constants, a creature's status and fault codes, the steps the reflection acts at, the
columns of the per-step
accumulators, and the one record layout of a step from which both the kernels' column
constants (``H_<NAME>``) and the host's field names (jellywarp.records) come.

Warp compiles one module per name on first use (seconds on the CPU): the step's kernels are
spread over several files by phase but compile into two modules, the water's and the body's,
named here and passed as ``@wp.kernel(module=...)``.
"""

import warp as wp

FLUID_MODULE = "jellywarp.kernels.fluid"   # the water's kernels (any file of kernels/)
BODY_MODULE = "jellywarp.kernels.bell"     # the body's kernels

ZERO = wp.constant(wp.float64(0.0))
ONE = wp.constant(wp.float64(1.0))
TWO = wp.constant(wp.float64(2.0))
HALF = wp.constant(wp.float64(0.5))
DIM = wp.constant(wp.float64(2.0))  # d, the number of space dimensions
FAR = wp.constant(wp.float64(1.0e300))
HIDDEN = wp.constant(wp.float64(1.0e9))   # where samples that carry no water are sent [m]

RUNNING = wp.constant(0)   # status of a creature: still stepping
DONE = wp.constant(1)      # ran all its steps
FAILED = wp.constant(2)    # stopped by a check (fault says which)


@wp.func
def reflects_at(reflecting: int, step: int) -> bool:
    """Whether method.projection = reflect acts at this step: every odd one (step 0 projects, so
    a start out of balance is not reflected). The water (kernels.fluid.advect_in_box), a free
    body (kernels.bell_coupling.move_body) and its record (kernels.bell_move.record_body)."""
    return reflecting != 0 and step % 2 == 1


@wp.func
def carried_velocity(u_proj: wp.vec2d, u_star: wp.vec2d, walled_force: wp.vec2d,
                     dt: wp.float64, reflecting: int, step: int) -> wp.vec2d:
    """What a particle carries from its node into the move [m/s]: u**, or with
    method.projection = reflect at odd steps 2 u** - u* + dt f_w (kernels.fluid.advect_in_box;
    the increment remap's values at rest, kernels.remap.rest_values)."""
    if reflects_at(reflecting, step):
        return u_proj + (u_proj - u_star) + walled_force * dt
    return u_proj


# columns of the per-creature accumulators acc[b, :], zeroed every step
ACC_KINETIC = wp.constant(0)      # kinetic energy of the water [J/m]
ACC_MAX_SPEED = wp.constant(1)    # max |u| [m/s]
ACC_DIV_BEFORE = wp.constant(2)   # max |div u*| [1/s]
ACC_DIV_AFTER = wp.constant(3)    # max |div u**| [1/s]
ACC_FORCE_A = wp.constant(4)      # y wall force of P_a [N/m]
ACC_FORCE_B = wp.constant(5)      # y wall force of P_b per unit body velocity [N s/m^2]
ACC_PAPER_PRESSURE = wp.constant(6)   # eqs. 10-12 pressure force, y [N/m]
ACC_PAPER_VISCOUS = wp.constant(7)    # eqs. 10-12 viscous force, y [N/m]
ACC_INSIDE = wp.constant(8)       # moved particles that ended the step inside a body
ACC_REFLECTED = wp.constant(9)    # moved particles reflected off a body
ACC_VISCOUS_X = wp.constant(10)   # viscous force of the water-body pairs of eq. 5, x [N/m]
ACC_VISCOUS_Y = wp.constant(11)   # the same, y [N/m]
ACC_PRESSURE_X = wp.constant(12)  # wall pressure force, x [N/m]
NUM_ACC = 13

# fault codes: the first check a creature fails (the host turns them into messages)
FAULT_NONE = wp.constant(0)
FAULT_KINETIC = wp.constant(1)        # kinetic energy not finite
FAULT_SPEED = wp.constant(2)          # max speed not finite
FAULT_DIVERGENCE = wp.constant(3)     # divergence not finite
FAULT_RESIDUAL = wp.constant(4)       # solver residual not finite
FAULT_CFL = wp.constant(5)            # CFL number past time.max_cfl (value: the CFL number)
FAULT_ADDED_MASS = wp.constant(6)     # added mass not positive (value: the added mass)
FAULT_STENCIL = wp.constant(7)        # a wall element sees no water node
FAULT_INSIDE = wp.constant(8)         # a particle ended the step inside the body (value: count)
FAULT_VELOCITY = wp.constant(9)       # the body's velocity is not finite
FAULT_SBP = wp.constant(10)           # method.pressure_rows = sbp's operators not built (why: host)

# The record of one step, column by column: name, unit, meaning. A fluid batch keeps the
# water's columns, a batch with bodies the body's after them.
FLUID_RECORD = (
    ("time", "s", "time at the end of the step"),
    ("dt", "s", "the step"),
    ("solver_residual", "1", "worst relative residual of eq. 9's solves"),
    ("kinetic_energy", "J/m", "kinetic energy of the water"),
    ("max_speed", "m/s", "largest |u| at a water node"),
    ("max_divergence_before", "1/s", "largest |div u*| before the projection"),
    ("max_divergence", "1/s", "largest |div u**| after it"),
)
BODY_RECORD = (
    ("body_y", "m", "the body's place along y in the world (the grid's following included)"),
    ("body_v", "m/s", "its velocity"),
    ("added_mass", "kg/m", "the added mass of the implicit coupling"),
    ("bending_energy", "1", "bending energy of the stroke's row (sec. 5)"),
    ("force_wall", "N/m", "the wall pressure force that drove it"),
    ("force_paper_pressure", "N/m", "eqs. 10-12 pressure force"),
    ("force_paper_viscous", "N/m", "eqs. 10-12 viscous force"),
    ("inside", "1", "moved particles that ended the step inside it"),
    ("reflected", "1", "moved particles reflected off it"),
    ("force_pressure_x", "N/m", "the wall pressure force along x, -sum P n_x ds (P at the "
     "velocity the pressure is taken at)"),
    ("force_viscous", "N/m", "the viscous force of eq. 5's water-body pairs along y (what the "
     "no-slip wall's viscous stress gives the body; it drives the body only with "
     "method.wall_viscosity = \"pairs\" or \"extrapolated\")"),
    ("force_viscous_x", "N/m", "the same along x"),
    ("force_total", "N/m", "the water's force on the body along y: force_wall + force_viscous"),
)
NUM_FLUID_FIELDS = len(FLUID_RECORD)
NUM_BODY_FIELDS = len(BODY_RECORD)

# H_TIME, H_DT, H_SOLVER_RESIDUAL, ..., H_BODY_Y, ..., H_REFLECTED: the column of each field
for _column, (_name, _unit, _meaning) in enumerate(FLUID_RECORD + BODY_RECORD):
    globals()[f"H_{_name.upper()}"] = wp.constant(_column)
