"""tools/near_wall_fit.py (issue 18, item 2): the host prototype of eq. 9's rows beside a wall
as a quadratic least-squares fit with the wall's Neumann data. Its pipeline reproduces the
code's added mass; its rows are consistent where the cut operators are not; and its added mass
converges at second order where the code's is first."""

import importlib.util
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "near_wall_fit.py"
NARROW = ["method.inactive_band=0.01"]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("near_wall_fit", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_fit_rows_added_mass_converges_at_second_order(tool):
    """12.5 and 25 nodes per D, the centre off the lattice's symmetry: the code's matrix solved
    on the host gives the code's added mass; the fit rows' error falls with order >= 1.5 (the
    measured errors +2.24% and +0.73%), the code's is worse at both grids (-4.9%, -2.5%)."""
    coarse = tool.added_mass(50, NARROW, offset=0.37)
    fine = tool.added_mass(100, NARROW, offset=0.37)
    for r in (coarse, fine):
        assert r["scheme"] == pytest.approx(r["code"], abs=1e-9)
        assert abs(r["fit"]) < abs(r["code"])
    assert abs(fine["fit"]) < 0.01
    assert tool.order(coarse["fit"], fine["fit"], 50, 100) >= 1.5


def test_fit_rows_consistent_where_cut_operators_are_not(tool):
    """Manufactured fields within 3 h of the wall: the fit's gradient falls at second order and
    its Laplacian at first; eq. 9's cut Laplacian grows as 1/h (its error doubles)."""
    coarse, fine = (tool.consistency(tool.place(n, NARROW)) for n in (50, 100))
    grad = [r["gradient, fit rows"].max() for r in (coarse, fine)]
    lap = [r["Laplacian, fit rows"].max() for r in (coarse, fine)]
    cut = [r["Laplacian, cut"].max() for r in (coarse, fine)]
    assert tool.order(*grad, 50, 100) > 1.8
    assert tool.order(*lap, 50, 100) > 0.7
    assert cut[1] > 1.8 * cut[0]
    assert lap[1] < 0.02 * cut[1]
