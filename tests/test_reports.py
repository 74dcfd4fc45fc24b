"""Reports and solver selection."""

import builtins
import csv
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from jellywarp.cli import main
from jellywarp.solvers import SolverUnavailable, UmfpackSolver, make_solver, relative_residual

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


def test_benchmark_prints_the_split(capsys):
    assert main(["benchmark", "--sizes", "8,12", "--steps", "2"]) == 0
    out = capsys.readouterr().out
    for word in ("neighbours", "assembly", "solve", "rest", "factor"):
        assert word in out
    assert len([l for l in out.splitlines() if l.strip().startswith(("8x8", "12x12"))]) == 2


def test_umfpack_solves_an_unsymmetric_system():
    rng = np.random.default_rng(3)
    a = sp.random(300, 300, density=0.02, random_state=4, format="csr") + sp.eye(300) * 5
    b = rng.normal(size=300)
    s = make_solver("umfpack")
    s.factor(a.tocsr())
    assert relative_residual(a, s.solve(b), b) < 1e-12


def test_missing_umfpack_is_reported_not_replaced(monkeypatch):
    real_import = builtins.__import__

    def no_umfpack(name, *args, **kwargs):
        if name.startswith("scikits"):
            raise ImportError("No module named 'scikits'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_umfpack)
    with pytest.raises(SolverUnavailable, match="scikit-umfpack"):
        UmfpackSolver()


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
