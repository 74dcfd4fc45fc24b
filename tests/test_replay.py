"""Replayed kinematics (bell.kinematics = "file"): reading, interpolating, refusing, running."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from jellywarp.bell import BellKinematics, polygon_area
from jellywarp.replay import ReplayKinematics, write_csv, write_npz
from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene, with_values
from jellywarp.swim import fitness

SMALL = Path(__file__).parent.parent / "scenes" / "aurelia_small.toml"


def thin_plate_file(path, phases):
    """The default small bell's thin-plate stroke written as contours at ``phases``."""
    scene = load_scene(SMALL)
    k = BellKinematics(scene.bell)
    write_npz(path, phases, [k.contour(p * k.period) for p in phases])
    return scene, k


def replayed(scene, path, **more):
    return with_values(scene, {"bell.kinematics": "file", "bell.kinematics_file": str(path),
                               **more})


def test_the_thin_plate_stroke_replayed_converges_to_itself(tmp_path):
    errors = []
    for count in (10, 20, 40):
        scene, k = thin_plate_file(tmp_path / f"s{count}.npz", np.arange(count) / count)
        r = ReplayKinematics(replayed(scene, tmp_path / f"s{count}.npz").bell)
        times = np.linspace(0.0, k.period, 81)
        errors.append(max(np.abs(r.contour(t) - k.contour(t)).max() for t in times))
        # at the file's phases the contour is the file's (the area kept to round-off)
        assert np.abs(r.contour(0.5 * k.period) - k.contour(0.5 * k.period)).max() < 1e-6
        assert r.area_correction < 1e-4
        assert math.isnan(r.bending_energy(0.2))
    # measured: 0.115, 0.027, 0.0045 mm; the periodic cubic spline converges about as K^-2
    assert errors[0] < 2e-4 and errors[1] < 5e-5 and errors[2] < 1e-5
    assert errors[0] / errors[1] > 3 and errors[1] / errors[2] > 3


def test_a_replayed_thin_plate_stroke_swims_as_the_thin_plate_one(tmp_path):
    scene, _ = thin_plate_file(tmp_path / "s.npz", np.arange(20) / 20)
    scene = with_values(scene, {"time.end": 1.0})
    thin, _ = run_scene(scene, progress=False)
    replay, _ = run_scene(replayed(scene, tmp_path / "s.npz"), progress=False)
    # measured over two cycles: 5.13 mm both (5.131 and 5.130)
    assert replay.swim["distance"] == pytest.approx(thin.swim["distance"], rel=0.01)
    assert math.isnan(replay.swim["bending_energy"]) and math.isnan(replay.swim["fitness"])
    assert replay.swim["area_correction"] < 1e-4
    assert math.isfinite(thin.swim["bending_energy"]) and "area_correction" not in thin.swim


def test_eq13_leaves_out_a_term_of_weight_zero():
    w = dataclasses.make_dataclass("W", ["w_v", "w_b", "w_e"])
    assert fitness(0.01, float("nan"), 0.002, w(0.4, 0.0, 0.3)) == pytest.approx(
        0.4 * 0.01 - 0.3 * 0.002)
    assert math.isnan(fitness(0.01, float("nan"), 0.002, w(0.4, 0.3, 0.3)))


def circle(radius, n, centre=(0.0, 0.02)):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)


def test_csv_of_any_node_count_and_orientation_keeps_the_area_and_reports_it(tmp_path):
    # a clockwise circle pulsing by 5% in radius (10% in area), 30 and 50 nodes
    contours = [circle(0.02, 30)[::-1], circle(0.021, 50)[::-1], circle(0.0205, 30)[::-1]]
    write_csv(tmp_path / "c.csv", [0.0, 0.4, 0.7], contours)
    scene = replayed(load_scene(SMALL), tmp_path / "c.csv")
    r = ReplayKinematics(scene.bell)
    area0 = polygon_area(r.contour(0.0))
    assert area0 > 0   # turned counter-clockwise
    for t in np.linspace(0.0, 1.0, 17):
        assert polygon_area(r.contour(t)) == pytest.approx(area0, rel=1e-6)
    # the 50-node circle of 1.05 times the radius is the farthest from phase 0's area
    assert r.area_correction == pytest.approx(polygon_area(contours[1][::-1]) / area0 - 1)
    assert 0.09 < r.area_correction < 0.13
    assert r.contour(0.3).shape == (scene.bell.nodes, 2)


def figure_eight(n=40):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([0.03 * np.sin(2 * t), 0.02 + 0.02 * np.sin(t)], axis=1)


@pytest.mark.parametrize("build, words", [
    (lambda: ([0.0, 0.5], [circle(0.02, 40), figure_eight()]), "phase 0.5 crosses itself"),
    (lambda: ([0.0, 0.3], [circle(0.02, 40), circle(0.02, 40)[::-1]]),
     "changes topology at phase 0.3"),
    # the first node jumps half way round: between the phases the contour turns inside out
    (lambda: ([0.0, 0.5], [circle(0.02, 40), np.roll(circle(0.02, 40), 20, axis=0)]),
     "between phases 0 and 0.5"),
    (lambda: ([0.2, 0.1], [circle(0.02, 40), circle(0.02, 40)]), "increase strictly"),
    (lambda: ([0.0, 1.0], [circle(0.02, 40), circle(0.02, 40)]), "within \\[0, 1\\)"),
    (lambda: ([0.0], [np.full((40, 2), np.nan)]), "finite"),
])
def test_bad_kinematics_files_are_refused_naming_the_phase(tmp_path, build, words):
    phases, contours = build()
    write_npz(tmp_path / "bad.npz", phases, contours)
    with pytest.raises(SceneError, match=words):
        replayed(load_scene(SMALL), tmp_path / "bad.npz")


def test_kinematics_keys_are_checked_together(tmp_path):
    scene = load_scene(SMALL)
    write_npz(tmp_path / "c.npz", [0.0], [circle(0.02, 40)])
    with pytest.raises(SceneError, match="needs bell.kinematics_file"):
        with_values(scene, {"bell.kinematics": "file"})
    with pytest.raises(SceneError, match="set bell.kinematics = \"file\""):
        with_values(scene, {"bell.kinematics_file": str(tmp_path / "c.npz")})
    with pytest.raises(SceneError, match="file not found"):
        replayed(scene, tmp_path / "missing.npz")
    with pytest.raises(SceneError, match="has none"):
        replayed(scene, tmp_path / "c.npz", **{"bell.wall_tangential": "material"})
    with pytest.raises(SceneError, match="has none to evolve"):
        replayed(scene, tmp_path / "c.npz", **{"evolve.optimizer": "ga"})
    (tmp_path / "h.csv").write_text("t,x,y\n0,0,0\n")
    with pytest.raises(SceneError, match="header phase,x,y"):
        replayed(scene, tmp_path / "h.csv")
    write_npz(tmp_path / "far.npz", [0.0], [circle(0.02, 40, centre=(0.2, 0.0))])
    with pytest.raises(SceneError, match="does not fit the box"):
        replayed(scene, tmp_path / "far.npz")


def test_a_scene_file_names_its_kinematics_file_from_its_own_folder(tmp_path):
    write_npz(tmp_path / "c.npz", [0.0, 0.5], [circle(0.02, 40), circle(0.021, 40)])
    text = SMALL.read_text().replace("[bell]", '[bell]\nkinematics = "file"\n'
                                     'kinematics_file = "c.npz"')
    (tmp_path / "s.toml").write_text(text)
    scene = load_scene(tmp_path / "s.toml")
    assert Path(scene.bell.kinematics_file) == (tmp_path / "c.npz").resolve()
