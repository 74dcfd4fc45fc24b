"""method.pressure_rows = fit (kernels/wall_fit.py): eq. 9's rows beside a cut body as the
Laplacian of a quadratic least-squares fit with the wall's Neumann data, the divergence and
the projection's gradient there from fits, the wall pressure read from the fits at the wall.
Against the host prototype (tools/near_wall_fit.py), Archimedes, the struck cylinder's impulse,
the divergence of a linear field, and the keys it refuses."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import warp as wp

from jellywarp.kernels import wall_fit as KF
from jellywarp.reports import coupling_cases
from jellywarp.scene import SceneError, load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
FIT = ["method.pressure_rows=fit"]


def _tool():
    spec = importlib.util.spec_from_file_location("near_wall_fit",
                                                  ROOT / "tools" / "near_wall_fit.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_fit_rows_give_the_host_prototypes_added_mass():
    """The kernels' added mass (12.5 and 25 per D, both bands) is the NumPy prototype's to
    1e-10: +1.738% and +0.554% with the band 0.01, +6.153% and +1.611% with 0.3."""
    tool = _tool()
    for band in (0.01, 0.3):
        sets = [f"method.inactive_band={band}"]
        for n in (50, 100):
            kernels = coupling_cases.added_mass(SCENES, n, sets=[*FIT, *sets])["error"]
            host = tool.added_mass(n, sets)["fit"]
            assert kernels == pytest.approx(host, abs=1e-10), (band, n)
    assert 0.005 < host < 0.02


@pytest.mark.parametrize("centre", ["[0.1,0.1]", "[0.1027,0.0981]"], ids=["on", "off"])
def test_fit_rows_push_with_archimedes(centre, device):
    """A cylinder held in a resting column under gravity (10 per D, 50 steps): rho g A to
    round-off on and off the lattice's symmetry with either band (the hydrostatic field is
    quadratic, so the fits hold it exactly), and the water stays at rest."""
    for band in (0.01, 0.3):
        sets = [f"body.position={centre}", f"method.inactive_band={band}", *FIT]
        row = coupling_cases.archimedes(SCENES, 10, device, sets)
        assert abs(row["error"]) < 1e-12
        assert row["max_speed"] < 1e-10


def test_struck_cylinder_takes_the_added_mass_impulse():
    """Struck to V0 in still water, the first step leaves V1 = m V0 / (m + m_a) with m_a that
    step's added mass: the water's u* at the wall, extrapolated by the fits, is zero, so only
    the wall's own velocity sets the Neumann data."""
    batch = coupling_cases._cylinder(SCENES / "still_water.toml", (40, 40), 0.01, 3,
                                     coupling_cases.V0, FIT)
    batch.step()
    body = batch.bodies.body
    m, m_a = float(body.mass.numpy()[0]), float(body.added_mass.numpy()[0])
    assert m_a > 0.9 * m
    expected = m * coupling_cases.V0 / (m + m_a)
    assert float(body.v.numpy()[0]) == pytest.approx(expected, rel=1e-12)


def test_fit_divergence_is_exact_for_a_linear_field():
    """The divergence fit at the fit rows beside a cut cylinder returns tr(A) for u* = A x + b
    to round-off (the cut eq. 7 there is off by up to half of it)."""
    batch = coupling_cases._cylinder(SCENES / "still_water.toml", (40, 40), 0.01, 3, 0.0, FIT)
    batch.advance_to("pressure")
    bodies, w, n = batch.bodies, batch.work, batch.N
    x = batch.model.x.numpy()
    a = np.array([[0.3, -1.1], [0.7, 0.5]])
    u = w.u_star.numpy()
    u[0] = x @ a.T + np.array([0.02, -0.01])
    w.u_star.assign(u)
    div = wp.zeros((1, n), dtype=wp.float64, device=batch.device)
    rhs = wp.zeros((1, n), dtype=wp.float64, device=batch.device)
    wp.launch(KF.fit_divergence, (1, n), [batch.grid, bodies.presence, bodies.params,
                                          batch.counters, bodies.fit, w.u_star, div, rhs],
              device=batch.device)
    rows = bodies.fit.row.numpy()[0] == 2
    assert rows.sum() > 30
    np.testing.assert_allclose(div.numpy()[0][rows], np.trace(a), rtol=0, atol=1e-12)


@pytest.mark.parametrize("key", ["method.wall_gradient=closed",
                                 "method.wall_interpolation=neumann",
                                 "method.coupling=penalization", "method.remap=mls2_increment"])
def test_fit_rows_refuse_the_other_wall_treatments(key):
    """The fit rows read their own wall pressure and take their own divergence and gradient;
    their projection amplifies a mode by the wall (gain 1.020, as the cut gradient's 1.032),
    so the increment remap, which only the plain fit's smoothing keeps stable there, is
    refused with them as with the cut gradient."""
    with pytest.raises(SceneError, match="method.pressure_rows"):
        load_scene(SCENES / "validation" / "cylinder_at_rest.toml", [*FIT, key])
