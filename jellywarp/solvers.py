"""Pressure solvers behind one small interface: factor a sparse matrix once, then solve.

A backend is chosen by name in the scene (``[solver] name``). ``umfpack`` (the default, exact
LU through scikit-umfpack) is the only one so far; others plug in through :data:`BACKENDS`.
There is no silent fallback: if scikit-umfpack is missing, :func:`make_solver` says so.
"""

import numpy as np
import scipy.sparse as sp


class SolverUnavailable(RuntimeError):
    """The named backend cannot run here; the message says why and how to fix it."""


class UmfpackSolver:
    """Sparse LU by UMFPACK (Davis 2004), the paper's solver. Factor once, back-substitute often."""

    name = "umfpack"

    def __init__(self):
        try:
            import scikits.umfpack as umfpack
        except ImportError as err:
            raise SolverUnavailable(
                "the pressure solver 'umfpack' needs scikit-umfpack, which is not installed "
                f"({err}); run ./setup.sh, which builds it against the system SuiteSparse") from None
        self._umfpack = umfpack
        self._lu = None
        self.matrix = None

    def factor(self, matrix: sp.csr_matrix) -> None:
        self.matrix = matrix.tocsc()
        self._lu = self._umfpack.splu(self.matrix)

    def solve(self, rhs: np.ndarray, tolerance: float = 1e-11, refinements: int = 2) -> np.ndarray:
        """x with A x = rhs; while ||A x - b|| / ||b|| > tolerance, up to ``refinements``
        steps of iterative refinement with the same factors (x += A^-1 (b - A x))."""
        if self._lu is None:
            raise RuntimeError("factor() must be called before solve()")
        x = self._lu.solve(rhs)
        norm_b = np.linalg.norm(rhs)
        for _ in range(refinements):
            r = rhs - self.matrix @ x
            if norm_b == 0 or np.linalg.norm(r) <= tolerance * norm_b:
                break
            x = x + self._lu.solve(r)
        return x


BACKENDS = {"umfpack": UmfpackSolver}


def make_solver(name: str):
    """The backend called ``name``."""
    if name not in BACKENDS:
        raise SolverUnavailable(f"unknown pressure solver {name!r}; known: {', '.join(BACKENDS)}")
    return BACKENDS[name]()


def relative_residual(matrix: sp.spmatrix, x: np.ndarray, rhs: np.ndarray) -> float:
    """||A x - b|| / ||b|| (0 for b = 0 and x = 0)."""
    norm_b = np.linalg.norm(rhs)
    r = np.linalg.norm(matrix @ x - rhs)
    return float(r / norm_b) if norm_b > 0 else float(r)
