"""jellywarp.sbp (method.pressure_rows = "sbp", issue 18, item 2) on the cut cylinder of
tools/near_wall_sbp.py: the summation-by-parts gradient and its adjoint divergence. The
identities hold to round-off, both operators are exact on linear fields, the projection does
not amplify in the water's energy and leaves no divergence beside the wall, and the added mass
and a manufactured projection converge at second order."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

TOOL = Path(__file__).resolve().parents[1] / "tools" / "near_wall_sbp.py"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("near_wall_sbp", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules["near_wall_sbp"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def coarse(tool):
    """12.5 nodes per D, the centre off the lattice's symmetry."""
    g = tool.cylinder(50, 0.37)
    return g, tool.Projection(g, interior="wide")


def test_summation_by_parts_and_exact_on_linear_fields(tool, coarse):
    """Q + Q^T = E^T W N E within 4 h of the cylinder; G and D reproduce 1, x and y at every
    node there (D with the wall moving as the field); the volumes' moments are the polygonal
    water's."""
    g, P = coarse
    near = g.dist < 4 * g.h
    for a, Q in enumerate((P.Qx, P.Qy)):
        B = (g.E.T @ sp.diags(g.w * g.nq[:, a]) @ g.E).toarray()
        sym = (Q + Q.T).toarray() - B
        assert np.abs(sym[near][:, near]).max() < 1e-15
    for field, grad in ((np.ones(g.N), (0, 0)), (g.x[:, 0], (1, 0)), (g.x[:, 1], (0, 1))):
        got = np.stack([P.Gx @ field, P.Gy @ field], 1)[near]
        assert np.abs(got - grad).max() < 1e-9
    rng = np.random.default_rng(3)
    A, b = rng.standard_normal((2, 2)), rng.standard_normal(2)
    u, u_wall = g.x @ A.T + b, g.q @ A.T + b
    div = (P.div_h(u) + P.wall_flux(u_wall)) / g.V
    assert np.abs(div[near] - np.trace(A)).max() < 1e-8
    area = tool.BOX ** 2 - np.pi * tool.R ** 2
    assert g.V.sum() == pytest.approx(area, rel=1e-4)
    assert g.V.min() > 0.1 * g.h ** 2


def test_momentum_exchanged_exactly_and_archimedes(tool, coarse):
    """A pressure beside the body (random, zero beyond 3 h): the water's momentum change
    sum_i V_i (G p)_i is exactly minus the body's, sum_q w_q n_q (E p)_q. A linear pressure's
    force is its gradient times the polygon's area (Archimedes)."""
    g, P = coarse
    p = np.where(g.dist < 3 * g.h, np.random.default_rng(5).standard_normal(g.N), 0.0)
    water = np.array([g.V @ (P.Gx @ p), g.V @ (P.Gy @ p)])
    wall = (g.w[:, None] * g.nq * (g.E @ p)[:, None]).sum(0)
    assert np.abs(water - wall).max() < 1e-12 * np.abs(wall).max()
    a, b = g.poly, g.ends
    polygon = 0.5 * (a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]).sum()
    force = (g.w[:, None] * g.nq * (g.E @ (3.0 * g.x[:, 1] - 2.0 * g.x[:, 0]))[:, None]).sum(0)
    assert force == pytest.approx(-polygon * np.array([-2.0, 3.0]), rel=1e-10)


def test_projection_contracts_and_leaves_no_divergence_beside_the_wall(tool, coarse):
    """Random fields: |P u|_V <= |u|_V (the gain's bound) and V D u** = 0 to round-off within
    2 h of the wall (the checkerboard penalty acts beyond 5 h); the power iteration's gain."""
    g, P = coarse
    rng = np.random.default_rng(7)
    weight = np.sqrt(g.V)[:, None]
    zero = np.zeros_like(g.q)
    near = g.dist < 2 * g.h
    for _ in range(3):
        u = rng.standard_normal((g.N, 2))
        v, _ = P.project(u, zero)
        assert np.linalg.norm(v * weight) <= np.linalg.norm(u * weight) * (1 + 1e-12)
        div = P.div_h(v) / g.V
        assert np.abs(div[near]).max() * g.h < 1e-10
    largest, beside, _ = tool.gain(g, P, iterations=30)
    assert largest <= 1 + 1e-12 and beside < 1e-10


def test_added_mass_and_manufactured_projection_converge_at_second_order(tool, coarse):
    """12.5 and 25 per D off the lattice's symmetry: added mass +2.87%, +0.50% (order 2.5) and
    the pressure of a projected gradient field within 3 h of the wall 2.8%, 0.34% (order 3):
    both orders >= 1.5."""
    g, P = coarse
    fine_g = tool.cylinder(100, 0.37)
    fine = tool.Projection(fine_g, interior="wide")
    errors = [tool.added_mass(g, P), tool.added_mass(fine_g, fine)]
    assert 0 < errors[1] < 0.01
    assert np.log2(errors[0] / errors[1]) >= 1.5
    pressure = [tool.manufactured(g, P)["pressure 0-3 h"],
                tool.manufactured(fine_g, fine)["pressure 0-3 h"]]
    assert pressure[1] < 0.01
    assert np.log2(pressure[0] / pressure[1]) >= 1.5


def test_compact_interior_keeps_the_projection_exact_beside_the_wall(tool, coarse):
    """K = D G within 5 h blended into eq. 9's compact Laplacian by 7 h: symmetric, about 23
    entries a row at 12.5 per D (D G's own: 66), no divergence within 2 h, a gain not above 1
    (measured: the blend is not a proof), the added mass still +2.7%."""
    g, _ = coarse
    P = tool.Projection(g, interior="compact")
    assert abs(P.K - P.K.T).max() < 1e-12
    assert P.K.nnz / g.N < 25
    largest, beside, _ = tool.gain(g, P, iterations=60)
    assert largest <= 1 + 1e-9 and beside < 1e-10
    assert 0.02 < tool.added_mass(g, P) < 0.035
