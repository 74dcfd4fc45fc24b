"""The arguments many kernels share, grouped as Warp structs (one launch argument each, named
fields instead of positions: two float64 arrays swapped no longer compile silently)."""

import warp as wp


@wp.struct
class Grid:
    """The static node grid the operators read (jellywarp.fluid.FluidModel)."""

    x: wp.array(dtype=wp.vec2d)          # (N + G) node and ghost positions [m]
    re: wp.array(dtype=wp.float64)       # (N) effective radii [m]
    nbr: wp.array2d(dtype=wp.int32)      # (N, W) the uncut neighbour lists
    count: wp.array(dtype=wp.int32)      # (N) their lengths
    n0: wp.array(dtype=wp.float64)       # (N) number density n^0 (eq. 3)
    lam: wp.array(dtype=wp.float64)      # (N) the Laplacian's lambda (eq. 5) [m^2]


@wp.struct
class Presence:
    """What the water sees of the bodies (empty arrays without a body: nothing is cut)."""

    cut: wp.array3d(dtype=wp.uint8)          # (B, N, W) 1: pair k of node i is cut
    active: wp.array2d(dtype=wp.int32)       # (B, N) 1: a water node
    distance: wp.array2d(dtype=wp.float64)   # (B, N) distance to the body [m]
    contour: wp.array2d(dtype=wp.vec2d)      # (B, M) the body's contour [m]
    near_within: wp.float64                  # nodes this close remap with the hiding test [m]


@wp.struct
class Progress:
    """Each creature's place in its run: its step, its limit and dt, its status and fault."""

    step: wp.array(dtype=wp.int32)           # steps run
    n_steps: wp.array(dtype=wp.int32)        # steps to run
    dt: wp.array(dtype=wp.float64)           # its own time step [s]
    status: wp.array(dtype=wp.int32)         # layout RUNNING, DONE or FAILED
    fault: wp.array(dtype=wp.int32)          # the first failed check (layout FAULT_*)
    fault_value: wp.array(dtype=wp.float64)  # its offending value


@wp.struct
class BoxWalls:
    """The box the particles move in: its corners [m] and which sides are periodic."""

    lo: wp.vec2d
    hi: wp.vec2d
    periodic_x: int
    periodic_y: int


@wp.struct
class Pattern:
    """Where eq. 9's values go in its fixed CSR pattern (jellywarp.poisson.PressurePattern)."""

    row_start: wp.array(dtype=wp.int32)      # (N + 2) row offsets
    pair_slot: wp.array2d(dtype=wp.int32)    # (N, W) the value slot of node i's pair k
    diag_slot: wp.array(dtype=wp.int32)      # (N) the slot of node i's diagonal
    level: wp.float64                        # the border constant c
