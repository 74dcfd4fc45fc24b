"""What every solver backend shares: the error it raises when it cannot run, and the host
reference residual the tests compare the device's with."""

import numpy as np
import scipy.sparse as sp


class SolverUnavailable(RuntimeError):
    """The named backend cannot run here; the message says why and how to fix it."""


def relative_residual(matrix: sp.spmatrix, x: np.ndarray, rhs: np.ndarray) -> float:
    """||A x - b|| / ||b|| (0 for b = 0 and x = 0), on the host with scipy."""
    norm_b = np.linalg.norm(rhs)
    r = np.linalg.norm(matrix @ x - rhs)
    return float(r / norm_b) if norm_b > 0 else float(r)
