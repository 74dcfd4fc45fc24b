"""Eq. 9's solvers behind the batched interface on device arrays (jellywarp.solvers): one
analysis of a pattern, factorizations of a batch's value sets (one per creature, or one shared)
for the running creatures, solves of k right sides each with the residual computed on the
device; a singular value set marks its creature, not the batch; a missing backend is named."""

import builtins
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp
import warp as wp

from jellywarp.solvers import SolverUnavailable, UmfpackSolver, make_solver, relative_residual

N = 300


def _pattern():
    """A random unsymmetric 300 x 300 pattern with a strong diagonal, as the solver reads one
    (jellywarp.poisson.PressurePattern: size, row_start, columns, canonical)."""
    a = sp.csr_matrix(sp.random(N, N, density=0.02, random_state=4) + sp.eye(N) * 5)
    a.sort_indices()
    return SimpleNamespace(size=N, row_start=a.indptr, columns=a.indices, canonical=a.data)


def _value_sets(pattern, rng, count, first=0):
    """``count`` value sets of the pattern (explicit zeros included), set t's diagonal 5 + t."""
    diagonal = pattern.columns == np.repeat(np.arange(N), np.diff(pattern.row_start))
    out = []
    for trial in range(first, first + count):
        values = pattern.canonical * rng.uniform(0.5, 1.5, len(pattern.columns))
        values[rng.uniform(size=len(values)) < 0.2] = 0.0              # explicit zeros
        values[diagonal] = 5.0 + trial
        out.append(values)
    return np.array(out)


def _matrix(pattern, values):
    return sp.csr_matrix((values, pattern.columns, pattern.row_start), shape=(N, N))


def _solver(pattern, device, batch, rhs_count, value_sets):
    s = make_solver("umfpack")
    s.analyse(pattern, device, batch, rhs_count, value_sets)
    return s


def _f64(values, device):
    return wp.array(np.ascontiguousarray(values), dtype=wp.float64, device=device)


def _running(flags, device):
    return wp.array(np.array(flags, dtype=np.int32), dtype=wp.int32, device=device)


def _assert_solved(pattern, values, rhs, out, residual, b):
    """Creature b's residual is the worst of its right sides' relative residuals (scipy's)."""
    matrix = _matrix(pattern, values)
    expected = max(relative_residual(matrix, out[b, j], rhs[b, j]) for j in range(rhs.shape[1]))
    assert residual[b] == pytest.approx(expected, rel=1e-6)
    assert residual[b] < 1e-12


def test_umfpack_analyses_once_and_refactors_new_values_of_the_pattern(device):
    """One symbolic analysis, then numeric factorizations of a batch of three value sets of the
    same pattern (explicit zeros included), one per running creature: each creature solves its
    own unsymmetric systems (two right sides), its residual the worst of theirs. A creature not
    running is neither factored nor solved: its residual is 0, its solution untouched."""
    rng = np.random.default_rng(3)
    pattern = _pattern()
    s = _solver(pattern, device, 3, 2, 3)
    assert s.factorizations == 0
    values = _value_sets(pattern, rng, 3)
    rhs = rng.normal(size=(3, 2, N))
    out = wp.zeros((3, 2, N), dtype=wp.float64, device=device)
    s.factor(_f64(values, device), _running([1, 1, 1], device))
    assert s.factorizations == 3
    residual = s.solve(_f64(rhs, device), out, _running([1, 1, 1], device)).numpy()
    assert residual.shape == (3,)
    for b in range(3):
        _assert_solved(pattern, values[b], rhs, out.numpy(), residual, b)
    # new values of the same pattern, the middle creature stopped
    values = _value_sets(pattern, rng, 3, first=3)
    rhs = rng.normal(size=(3, 2, N))
    before = out.numpy()[1].copy()
    running = _running([1, 0, 1], device)
    s.factor(_f64(values, device), running)
    assert s.factorizations == 5
    residual = s.solve(_f64(rhs, device), out, running).numpy()
    for b in (0, 2):
        _assert_solved(pattern, values[b], rhs, out.numpy(), residual, b)
    assert residual[1] == 0.0
    np.testing.assert_array_equal(out.numpy()[1], before)


def test_a_singular_value_set_marks_its_creature_and_the_others_solve(device):
    """An all-zero value set cannot be factored: its creature's residual is infinite (what the
    step's check stops it on) and its solution untouched, while the others solve."""
    rng = np.random.default_rng(5)
    pattern = _pattern()
    s = _solver(pattern, device, 3, 2, 3)
    values = _value_sets(pattern, rng, 3)
    values[1] = 0.0
    rhs = rng.normal(size=(3, 2, N))
    out = wp.zeros((3, 2, N), dtype=wp.float64, device=device)
    running = _running([1, 1, 1], device)
    s.factor(_f64(values, device), running)
    assert s.factorizations == 3
    residual = s.solve(_f64(rhs, device), out, running).numpy()
    assert residual[1] == np.inf
    assert not out.numpy()[1].any()
    for b in (0, 2):
        _assert_solved(pattern, values[b], rhs, out.numpy(), residual, b)


def test_a_shared_value_set_is_factored_once_for_the_batch(device):
    """V = 1 (the water alone: one matrix for every creature): one factorization for a batch of
    three, each creature's right sides solved with it; none when no creature runs, and a
    creature not running is skipped."""
    rng = np.random.default_rng(7)
    pattern = _pattern()
    s = _solver(pattern, device, 3, 2, 1)
    values = _value_sets(pattern, rng, 1)
    rhs = rng.normal(size=(3, 2, N))
    out = wp.zeros((3, 2, N), dtype=wp.float64, device=device)
    s.factor(_f64(values, device), _running([0, 0, 0], device))
    assert s.factorizations == 0
    running = _running([1, 1, 1], device)
    s.factor(_f64(values, device), running)
    assert s.factorizations == 1
    residual = s.solve(_f64(rhs, device), out, running).numpy()
    for b in range(3):
        _assert_solved(pattern, values[0], rhs, out.numpy(), residual, b)
    rhs = rng.normal(size=(3, 2, N))
    before = out.numpy()[[0, 2]].copy()
    running = _running([0, 1, 0], device)
    s.factor(_f64(values, device), running)
    assert s.factorizations == 2
    residual = s.solve(_f64(rhs, device), out, running).numpy()
    _assert_solved(pattern, values[0], rhs, out.numpy(), residual, 1)
    assert residual[0] == 0.0 and residual[2] == 0.0
    np.testing.assert_array_equal(out.numpy()[[0, 2]], before)


def test_the_device_residual_is_scipys_bit_for_bit_on_the_cpu():
    """r = b - A x by the device's CSR kernel (solver.r, for the solution returned) equals
    scipy's b - A @ x bit for bit: the products summed along each row in CSR order."""
    rng = np.random.default_rng(11)
    pattern = _pattern()
    s = _solver(pattern, "cpu", 2, 2, 2)
    values = _value_sets(pattern, rng, 2)
    rhs = rng.normal(size=(2, 2, N))
    out = wp.zeros((2, 2, N), dtype=wp.float64, device="cpu")
    running = _running([1, 1], "cpu")
    s.factor(_f64(values, "cpu"), running)
    s.solve(_f64(rhs, "cpu"), out, running)
    r, x = s.r.numpy(), out.numpy()
    for b in range(2):
        matrix = _matrix(pattern, values[b])
        for j in range(2):
            np.testing.assert_array_equal(r[b, j], rhs[b, j] - matrix @ x[b, j])


def test_missing_umfpack_is_reported_not_replaced(monkeypatch):
    real_import = builtins.__import__

    def no_umfpack(name, *args, **kwargs):
        if name.startswith("scikits"):
            raise ImportError("No module named 'scikits'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_umfpack)
    with pytest.raises(SolverUnavailable, match="scikit-umfpack"):
        UmfpackSolver()
