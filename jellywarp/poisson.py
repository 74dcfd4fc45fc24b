"""Eq. 9 on a sparsity pattern that never changes (paper sec. 4 and 6, step 4).

The pressure Poisson matrix of a grid is the Laplacian eq. 5 of every node's uncut neighbour
pairs, bordered with a row and a column for the pressure level, a closed box leaving eq. 9
singular (P is defined up to a constant): the constraint sum(P) = 0 over the water nodes, with
a Lagrange multiplier that also absorbs the part of the right side the Neumann problem cannot
satisfy. Bordered, the system is [[L, c a], [c a^T, 0]], a the water mask, and its CSR pattern
is fixed per grid: row i holds node i, the columns of its neighbours (a ghost's column is its
source node) and the border column N; row N holds columns 0..N-1. A body only changes values:
the pairs it cuts hold explicit zeros and a node under it an identity row, written straight
into the pattern by the kernel ``pressure_matrix`` (so the pattern is ordered and analysed
once per run, and each step only refactors the numbers).

The pattern covers every pair a step can use because the effective radii are fixed per grid
(set once from the uncut lattice, with ghosts filling the box's edges, and capped at
``method.max_radius_ratio`` times the base radius): no growth of r_e near a body is built.

The border constant c is the mean |diagonal| of the uncut Laplacian (for a balanced pivot);
the solution does not depend on it (only the multiplier scales with 1/c).
"""

from dataclasses import dataclass

import numpy as np
import warp as wp

from jellywarp.kernels import fluid as K
from jellywarp.bodies import empty_presence
from jellywarp.kernels.structs import Pattern


@dataclass
class PressurePattern:
    """The fixed CSR pattern of the bordered eq. 9 of one grid (N + 1 rows).

    ``row_start`` (N + 2,) and ``columns`` (nnz,) are the CSR offsets and sorted column indices
    (int32); ``pair_slot[i, k]`` is the value slot of node i's neighbour pair k, ``diag_slot[i]``
    that of its diagonal; the border column N is the last slot of each row and row N holds
    columns 0..N-1 in order. ``canonical`` are the values of the uncut, all-water matrix."""

    size: int
    row_start: np.ndarray
    columns: np.ndarray
    pair_slot: np.ndarray
    diag_slot: np.ndarray
    level: float
    canonical: np.ndarray

    @property
    def nnz(self) -> int:
        return len(self.columns)


def build_pattern(nbr: np.ndarray, count: np.ndarray, column: np.ndarray) -> tuple:
    """The CSR pattern of the bordered matrix from the uncut neighbour table: nbr (N, W) point
    indices, count (N,), column (N + G,) the matrix column of each point (a ghost's is its
    source). Returns (row_start, columns, pair_slot, diag_slot) as int32 arrays."""
    n, width = nbr.shape
    k = np.arange(width)[None, :]
    used = k < count[:, None]
    rows = np.repeat(np.arange(n), width).reshape(n, width)
    pair_col = np.where(used, column[np.clip(nbr, 0, len(column) - 1)], -1)
    # every row: its diagonal, its neighbours' columns, the border column N
    r = np.concatenate([np.arange(n), rows[used], np.arange(n), np.full(n, n)])
    c = np.concatenate([np.arange(n), pair_col[used], np.full(n, n), np.arange(n)])
    keys = np.unique(r.astype(np.int64) * (n + 1) + c)
    key_rows = keys // (n + 1)
    row_start = np.zeros(n + 2, dtype=np.int64)
    np.add.at(row_start, key_rows + 1, 1)
    row_start = np.cumsum(row_start)
    columns = (keys % (n + 1)).astype(np.int32)
    slot = lambda rr, cc: np.searchsorted(keys, rr.astype(np.int64) * (n + 1) + cc)
    pair_slot = np.where(used, slot(rows, np.maximum(pair_col, 0)), 0).astype(np.int32)
    diag_slot = slot(np.arange(n), np.arange(n)).astype(np.int32)
    return row_start.astype(np.int32), columns, pair_slot, diag_slot


def assemble_canonical(model, row_start, columns, pair_slot, diag_slot) -> PressurePattern:
    """The pattern with the values of the uncut, all-water bordered matrix (assembled by the
    kernel ``pressure_matrix`` on the model's device) and the border constant chosen from them."""
    dev = model.device
    ints = dict(dtype=wp.int32, device=dev)
    pattern = Pattern()
    pattern.row_start = wp.array(row_start, **ints)
    pattern.pair_slot = wp.array(pair_slot, **ints)
    pattern.diag_slot = wp.array(diag_slot, **ints)
    values = wp.zeros((1, len(columns)), dtype=wp.float64, device=dev)
    grid, no_body = model.grid_struct(), empty_presence(1, dev)   # the uncut, all-water matrix
    running = wp.zeros(1, **ints)

    def assemble(level):
        pattern.level = level
        wp.launch(K.pressure_matrix, (1, model.N), [grid, no_body, pattern, running, values],
                  device=dev)
        return values.numpy()[0].copy()

    first = assemble(0.0)
    level = float(np.mean(np.abs(first[diag_slot])))
    return PressurePattern(model.N + 1, row_start, columns, pair_slot, diag_slot, level,
                           assemble(level))
