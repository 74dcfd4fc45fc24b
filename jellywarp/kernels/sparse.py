"""Warp kernels of the solvers' residual: r = b - A x for a batch of CSR value sets of one
pattern, and the relative residual ||r|| / ||b|| per creature (jellywarp.solvers)."""

import warp as wp

from .layout import FLUID_MODULE, RUNNING, ZERO

SKIPPED = wp.constant(0)   # solved[b]: the creature was not solved this step (not running)
SOLVED = wp.constant(1)
FAILED_FACTOR = wp.constant(2)   # its matrix could not be factored


@wp.kernel(module=FLUID_MODULE)
def csr_residual(row_start: wp.array(dtype=wp.int32), columns: wp.array(dtype=wp.int32),
                 values: wp.array2d(dtype=wp.float64), rhs: wp.array3d(dtype=wp.float64),
                 x: wp.array3d(dtype=wp.float64), solved: wp.array(dtype=wp.int32),
                 r: wp.array3d(dtype=wp.float64), norms: wp.array3d(dtype=wp.float64)):
    """Row i of right side j of creature b: r = b - A_b x (the products summed along the row in
    CSR order, as scipy does), and its squares summed into norms[b, j] = (|r|^2, |b|^2). A
    value set of one row (V = 1) is shared by the batch."""
    b, j, i = wp.tid()
    if solved[b] != SOLVED:
        return
    v = b
    if values.shape[0] == 1:
        v = 0
    ax = ZERO
    for s in range(row_start[i], row_start[i + 1]):
        ax += values[v, s] * x[b, j, columns[s]]
    ri = rhs[b, j, i] - ax
    r[b, j, i] = ri
    wp.atomic_add(norms, b, j, 0, ri * ri)
    wp.atomic_add(norms, b, j, 1, rhs[b, j, i] * rhs[b, j, i])


@wp.kernel(module=FLUID_MODULE)
def relative_residuals(norms: wp.array3d(dtype=wp.float64), solved: wp.array(dtype=wp.int32),
                       per_side: wp.array2d(dtype=wp.float64),
                       residual: wp.array(dtype=wp.float64)):
    """Creature b: ||r_j|| / ||b_j|| of each right side j (||r_j|| where b_j = 0) and the worst
    of them; 0 for a creature not solved, infinity for one whose factorization failed."""
    b = wp.tid()
    worst = ZERO
    for j in range(norms.shape[1]):
        value = ZERO
        if solved[b] == SOLVED:
            value = wp.sqrt(norms[b, j, 0])
            if norms[b, j, 1] > ZERO:
                value = value / wp.sqrt(norms[b, j, 1])
        per_side[b, j] = value
        worst = wp.max(worst, value)
    if solved[b] == FAILED_FACTOR:
        worst = wp.float64(wp.inf)
    residual[b] = worst


@wp.kernel(module=FLUID_MODULE)
def solvable(status: wp.array(dtype=wp.int32), fault: wp.array(dtype=wp.int32),
             running: wp.array(dtype=wp.int32)):
    """1 for a creature whose step goes on to the solve (running, no fault yet), else 0."""
    b = wp.tid()
    running[b] = 0
    if status[b] == RUNNING and fault[b] == 0:
        running[b] = 1
