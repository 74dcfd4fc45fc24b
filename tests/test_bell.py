"""Bell geometry, the thin-plate space mapping, bending energy and the gait phase (sec. 3, 5)."""

import numpy as np
import pytest

from jellywarp.bell import (BellError, BellShape, cardinal_spline, keep_area, outward_normals,
                            polygon_area, resample_contour, rest_contour)
from jellywarp.rbf import anchors, fit_volume_spline, gait_phase, stroke_map

AURELIA = BellShape(diameter=0.10, height=0.03, thickness=0.008, nodes=40)


def test_rest_contour_is_closed_ccw_even_and_has_the_ellipses_area():
    p = rest_contour(BellShape(0.10, 0.03, 0.008, nodes=400))
    a, b, t = 0.05, 0.03, 0.008
    exact = np.pi / 2 * (a * b - (a - t) * (b - t))
    assert polygon_area(p) == pytest.approx(exact, rel=1e-3)
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    assert seg.max() / seg.min() < 1.05
    q = rest_contour(AURELIA)
    assert q.shape == (40, 2) and polygon_area(q) > 0
    assert np.abs(q[:, 0]).max() <= a + 1e-12 and q[:, 1].max() <= b + 1e-12
    assert q[:, 1].min() >= -1e-12


@pytest.mark.parametrize("shape, word", [
    (BellShape(0.10, 0.03, 0.03), "thickness"),
    (BellShape(0.10, 0.03, 0.06), "thickness"),
    (BellShape(0.10, 0.03, 0.008, nodes=6), "at least 8"),
    (BellShape(-0.1, 0.03, 0.008), "positive"),
])
def test_impossible_bells_are_refused(shape, word):
    with pytest.raises(BellError, match=word):
        rest_contour(shape)


def test_outward_normals_point_out_of_the_bell():
    p = rest_contour(AURELIA)
    n = outward_normals(p)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    apex = np.argmax(p[:, 1])   # top of the exumbrella: normal points up
    assert n[apex, 1] > 0.99
    inner = np.argmin(np.where(np.abs(p[:, 0]) < 0.005, p[:, 1], np.inf))  # subumbrella apex
    assert n[inner, 1] < -0.99


def test_cardinal_spline_passes_through_its_nodes_and_resamples_evenly():
    p = rest_contour(AURELIA)
    curve = cardinal_spline(p, samples_per_segment=8)
    np.testing.assert_allclose(curve[::8], p, atol=1e-15)
    q = resample_contour(p * [1.0, 1.4])
    seg = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
    assert seg.max() / seg.min() < 1.15


def _stroke():
    p = rest_contour(AURELIA)
    fixed = anchors(p, np.array([0.0, 0.03]), np.array([0.0, 0.022]))
    q = np.array([[0.05, 0.0], [-0.05, 0.0], [0.046, 0.0], [-0.046, 0.0]])
    d = np.array([[0.035, 0.012], [-0.035, 0.012], [0.032, 0.011], [-0.032, 0.011]])
    return p, fixed, q, d, stroke_map(fixed, q, d)


def test_map_puts_control_points_where_asked_and_keeps_anchors():
    _, fixed, q, d, f = _stroke()
    np.testing.assert_allclose(f(q), d, atol=1e-12)
    np.testing.assert_allclose(f(fixed), fixed, atol=1e-12)
    assert f.bending_energy() > 0


def test_bending_energy_of_an_affine_map_is_zero():
    rng = np.random.default_rng(0)
    src = rng.uniform(-0.1, 0.1, (14, 2))
    a = np.array([[1.1, 0.2], [-0.15, 0.9]])
    f = fit_volume_spline(src, src @ a.T + [0.01, -0.02])
    assert abs(f.bending_energy()) < 1e-12
    pts = rng.uniform(-0.1, 0.1, (50, 2))
    np.testing.assert_allclose(f(pts), pts @ a.T + [0.01, -0.02], atol=1e-12)


def test_bending_energy_is_quadratic_in_the_phase():
    _, fixed, q, d, f = _stroke()
    half = stroke_map(fixed, q, q + 0.5 * (d - q))
    assert half.bending_energy() == pytest.approx(0.25 * f.bending_energy(), rel=1e-10)


def test_coincident_centres_are_refused():
    src = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="singular"):
        fit_volume_spline(src, src)


def test_gait_phase_profile():
    tc, te = 0.39, 0.61
    assert gait_phase(0.0, tc, te) == 0.0
    assert gait_phase(tc, tc, te) == pytest.approx(1.0)
    assert gait_phase(tc + te, tc, te) == pytest.approx(0.0, abs=1e-12)
    t = np.linspace(0, 2 * (tc + te), 2001)
    s = np.array([gait_phase(x, tc, te) for x in t])
    assert s.min() >= 0 and s.max() <= 1 and np.abs(np.diff(s)).max() < 0.01


def test_the_stroke_keeps_the_bell_area_within_one_percent():
    p, _, _, _, f = _stroke()
    a0 = polygon_area(p)
    for s in np.linspace(0, 1, 6):
        moved = resample_contour(p + s * f.displacement(p))
        kept = keep_area(moved, a0)
        assert polygon_area(kept) == pytest.approx(a0, rel=0.01)
    full = resample_contour(p + f.displacement(p))
    assert abs(polygon_area(full) / a0 - 1) > 0.01   # the raw map does change the area


def test_kinematics_keep_area_follow_controls_and_push_no_net_flux():
    from jellywarp.bell import BellKinematics
    from jellywarp.scene import Bell
    bell = Bell()
    kin = BellKinematics(bell)
    np.testing.assert_allclose(kin.contour(0.0), kin.rest)
    period = bell.t_cont + bell.t_exp
    times = np.linspace(0, period, 21)
    areas = [polygon_area(kin.contour(t)) for t in times]
    np.testing.assert_allclose(areas, kin.area, rtol=0.01)
    raw = resample_contour(kin.ellipse + kin._full)
    np.testing.assert_allclose(raw[0], bell.contracted_controls[0], atol=1e-12)  # node 0: a tip
    perimeter = np.linalg.norm(np.roll(raw, -1, 0) - raw, axis=1).sum()
    offset = abs(kin.area - polygon_area(raw)) / perimeter   # what keeping the area costs
    full = kin.contour(bell.t_cont)
    for d in bell.contracted_controls:   # the margin tips reach d_i up to that offset
        assert np.linalg.norm(full - d, axis=1).min() < 1.2 * offset
    assert kin.bending_energy(bell.t_cont) == pytest.approx(kin.full_bending_energy)
    assert kin.bending_energy(bell.t_cont / 2) == pytest.approx(0.25 * kin.full_bending_energy)
    # an incompressible stroke pushes no net volume: sum of V.n ds over the contour ~ 0, with
    # ds_i = |p_i+1 - p_i-1| / 2, for which n_i ds_i is exactly the area's gradient at node i
    t, dt = 0.2, 1e-4
    p, v = kin.contour(t), kin.wall_velocity(t, dt)
    ds = 0.5 * np.linalg.norm(np.roll(p, -1, 0) - np.roll(p, 1, 0), axis=1)
    flux = np.sum(np.einsum("ij,ij->i", v, outward_normals(p)) * ds)
    gross = np.sum(np.abs(np.einsum("ij,ij->i", v, outward_normals(p))) * ds)
    assert gross > 0 and abs(flux) < 0.02 * gross


def test_material_wall_velocity_adds_only_a_tangential_part():
    """bell.wall_tangential = material: the wall elements' velocities gain the material points'
    tangential velocity; their normal part (the wall's flux) is the discarding one's."""
    from jellywarp.bell import BellKinematics
    from jellywarp.scene import Bell
    from jellywarp.stroke import tabulate
    kin = BellKinematics(Bell())
    dt = kin.period / 40
    plain = tabulate(kin.contour, dt, 40, 0.002, True)
    material = tabulate(kin.contour, dt, 40, 0.002, True, material=kin.material_velocity)
    for k in (0, 8, 20, 30):
        c = plain.wall_count[k]
        n, v0, v1 = plain.wall_n[k, :c], plain.wall_v[k, :c], material.wall_v[k, :c]
        np.testing.assert_allclose(np.einsum("ij,ij->i", v1, n), np.einsum("ij,ij->i", v0, n),
                                   atol=1e-15)
        np.testing.assert_allclose(np.einsum("ij,ij->i", v0, n[:, ::-1] * [1, -1]), 0.0,
                                   atol=1e-15)
    # mid-contraction the margins slide along the contour about as fast as they move across it
    k = 8
    c = plain.wall_count[k]
    n = plain.wall_n[k, :c]
    tangential = np.abs(np.einsum("ij,ij->i", material.wall_v[k, :c], n[:, ::-1] * [1, -1]))
    normal = np.abs(np.einsum("ij,ij->i", plain.wall_v[k, :c], n))
    assert tangential.max() > 0.5 * normal.max()
    # the material points' velocity is the thin-plate map's: (s(t + dt) - s(t)) f(P)
    p = kin.rest[:1]
    expected = (kin.phase(dt) - kin.phase(0.0)) / dt * kin.map.displacement(p)
    np.testing.assert_allclose(kin.material_velocity(0.0, dt, p), expected, rtol=0.05)
