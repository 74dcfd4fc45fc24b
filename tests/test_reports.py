"""Reports and solver selection."""

import csv
from pathlib import Path

import numpy as np
import pytest

from jellywarp.cli import main
from jellywarp.solvers import SolverUnavailable, make_solver

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def test_convergence_report_writes_table_csv_and_png(tmp_path, capsys):
    args = ["report", "convergence", str(SCENES / "taylor_green.toml"), "--resolutions", "12,16,24",
            "--settings", "mls2/lattice,shepard/continuum", "--out", str(tmp_path),
            "--set", "time.end=0.1"]
    assert main(args) == 0
    text = (tmp_path / "taylor_green.txt").read_text()
    assert "order" in text and "nu_eff/nu" in text
    rows = list(csv.DictReader(open(tmp_path / "taylor_green.csv")))
    assert len(rows) == 6
    err = {(r["remap"], int(r["nx"])): float(r["error"]) for r in rows}
    assert err[("mls2", 24)] < err[("mls2", 16)] < err[("mls2", 12)]
    assert err[("shepard", 24)] > err[("mls2", 24)]
    png = (tmp_path / "taylor_green.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_benchmark_prints_the_split(capsys, tmp_path):
    assert main(["benchmark", "--sizes", "8,12", "--steps", "2", "--batch", "1,3",
                 "--csv", str(tmp_path / "b.csv")]) == 0
    out = capsys.readouterr().out
    for word in ("place", "factor", "solve", "remap", "launch", "Mp-st/s", "peak MB"):
        assert word in out
    assert len([l for l in out.splitlines() if l.strip().startswith(("8x8", "12x12"))]) == 4
    rows = list(csv.DictReader(open(tmp_path / "b.csv")))
    assert [int(r["creatures"]) for r in rows] == [1, 3, 1, 3]
    assert len({r["launches"] for r in rows}) == 1   # the same launches for every batch size
    assert main(["benchmark", "--sizes", "8", "--steps", "1", "--set", "fluid.viscosity=0.01"]) == 0
    assert main(["benchmark", "--sizes", "8", "--steps", "1", "--set", "fluid.viscosity=-1"]) == 2


def test_unknown_solver_name_is_refused():
    with pytest.raises(SolverUnavailable, match="unknown pressure solver"):
        make_solver("magic")


def test_plot_draws_a_frame(tmp_path, capsys):
    assert main(["run", str(SCENES / "cavity.toml"), "--out", str(tmp_path), "--quiet",
                 "--set", "domain.resolution=[12, 12]", "--set", "time.end=0.2"]) == 0
    assert main(["plot", str(tmp_path / "run.h5"), "--out", str(tmp_path / "f.png")]) == 0
    png = (tmp_path / "f.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    assert main(["plot", str(tmp_path / "missing.h5")]) == 2


def test_richardson_recovers_order_and_limit_of_a_power_law():
    from jellywarp.reports import richardson
    q = lambda h: 3.0 + 2.0 * h ** 1.7
    h = [0.2, 0.05, 0.1, 0.07]           # unsorted, unequal ratios: the three finest are used
    fit = richardson(h, [q(x) for x in h])
    assert fit["order"] == pytest.approx(1.7, abs=1e-9)
    assert fit["value"] == pytest.approx(3.0, abs=1e-9) and fit["reason"] == ""
    # converging from below works as well; a sign change or an equal pair gives no fit
    assert richardson(h, [3.0 - 2.0 * x ** 0.8 for x in h])["order"] == pytest.approx(0.8)
    assert "monotonically" in richardson([0.05, 0.07, 0.1], [1.0, 1.2, 1.1])["reason"]
    assert "monotonically" in richardson([0.05, 0.07, 0.1], [1.0, 1.0, 1.1])["reason"]
    assert "fewer than three" in richardson([0.05, 0.1], [1.0, 1.1])["reason"]
    assert "three different" in richardson([0.05, 0.05, 0.1], [1.0, 1.2, 1.3])["reason"]
    # halving h from 0.1 to 0.05 changes q more than from 0.2 to 0.1: p < 0, no fit
    no = richardson([0.05, 0.1, 0.2], [1.0, 1.5, 1.6])
    assert "order <= 0" in no["reason"] and np.isnan(no["value"])
    fit = richardson([0.05, 0.1, 0.2], [1.0, 1.1, 1.3])   # exactly first order
    assert fit["order"] == pytest.approx(1.0) and fit["value"] == pytest.approx(0.9)


def test_swimmer_convergence_report_writes_the_distance_table(tmp_path, capsys):
    from jellywarp.reports import richardson
    args = ["report", "convergence", str(SCENES / "aurelia_small.toml"), "--resolutions",
            "20,26,32", "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "extrapolated" in out or "no extrapolation" in out
    rows = list(csv.DictReader(open(tmp_path / "aurelia_small_swim.csv")))
    assert [(r["remap"], int(r["nx"])) for r in rows] == [
        ("mls2", 20), ("mls2", 26), ("mls2", 32), ("shepard", 20), ("shepard", 26),
        ("shepard", 32)]
    for r in rows:   # one cycle: the distance is the first entry of the run's own list
        assert float(r["distance"]) == pytest.approx(float(r["distance_per_cycle"].split()[0]),
                                                     rel=1e-5)
        assert 0 < float(r["distance"]) < 0.05 and float(r["wall_time"]) > 0
    for remap in ("mls2", "shepard"):   # against the extrapolated value, else the finest grid
        sel = [r for r in rows if r["remap"] == remap]
        fit = richardson([float(r["h"]) for r in sel], [float(r["distance"]) for r in sel])
        d0 = fit["value"] if not fit["reason"] else float(sel[-1]["distance"])
        for r in sel:
            assert float(r["departure"]) == pytest.approx(abs(float(r["distance"]) / d0 - 1))
    png = (tmp_path / "aurelia_small_swim.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_swimmer_study_reads_the_runs_back(tmp_path, capsys):
    """tools/swimmer_study.py on three short runs of aurelia_small: each row's mean is that of
    run.h5's distance per cycle over the chosen cycles, the change is relative to the finer
    grid, and the CSV holds the same numbers; runs that differ in a setting are refused."""
    import importlib.util

    import h5py

    from jellywarp.run import run_scene
    from jellywarp.scene import load_scene

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("swimmer_study",
                                                  root / "tools" / "swimmer_study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    runs = []
    for n in (24, 32, 40):
        out = tmp_path / f"n{n}"
        run_scene(load_scene(root / "scenes" / "aurelia_small.toml",
                             [f"domain.resolution=[{n},{n}]", "time.end=2"]), out,
                  progress=False)
        runs.append(out)
    table = tmp_path / "study.csv"
    assert study.main([str(r) for r in runs] + ["--cycles", "1-2", "--csv", str(table)]) == 0
    printed = capsys.readouterr().out
    assert "mean of cycles 1-2" in printed and ("observed order" in printed
                                                or "Richardson:" in printed)
    with open(table) as f:
        rows = list(csv.DictReader(f))
    assert [float(r["h_m"]) for r in rows] == pytest.approx([0.2 / 24, 0.2 / 32, 0.2 / 40])
    means = []
    for r, run in zip(rows, runs):
        with h5py.File(run / "run.h5") as f:
            per_cycle = f.attrs["distance_per_cycle"]
        means.append(per_cycle[:2].mean())
        assert float(r["mean_m"]) == pytest.approx(means[-1], rel=1e-12)
        assert float(r["cycle_2_m"]) == pytest.approx(per_cycle[1], rel=1e-12)
        assert float(r["inactive_band"]) == 0.3 and r["growth_m_per_cycle"] == "nan"  # 2 cycles
    assert float(rows[1]["change"]) == pytest.approx((means[0] - means[1]) / means[1])
    other = tmp_path / "nu"
    run_scene(load_scene(root / "scenes" / "aurelia_small.toml",
                         ["domain.resolution=[24,24]", "time.end=2", "fluid.viscosity=1e-4"]),
              other, progress=False)
    with pytest.raises(SystemExit, match="differ in viscosity"):
        study.main([str(runs[0]), str(other), "--cycles", "1-2"])
