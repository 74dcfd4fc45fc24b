"""`jellywarp report coupling`'s cases at coarse grids: the added mass against the panel
method's, the momentum budget's phases against the water's and the body's momentum, and the
command's table and files."""

import csv

import numpy as np
import pytest

from jellywarp.cli import main
from jellywarp.reports import coupling, coupling_cases as C
from jellywarp.reports.momentum import MomentumBudget

SCENES = coupling.SCENES


def test_added_mass_against_the_panel_method():
    """50 x 50 (12.5 nodes per diameter): +1.3% against the box's potential-flow value
    (measured +1.28%); 25 x 25: -5.3%."""
    row = C.added_mass(SCENES, 50)
    assert row["reference"] == pytest.approx(1000 * np.pi * 0.025**2 * 1.1135, rel=5e-4)
    assert 0.005 < row["error"] < 0.02


def test_momentum_budget_adds_up_to_the_waters_and_the_bodys_change():
    """The phases' shares sum to the change of water plus body momentum, computed directly
    from the state, to round-off (the budget misses nothing); the drift itself is the known
    shortfall (measured 24% of m V0 at 25 x 50 over 2 D of travel)."""
    steps = 20
    batch = C._cylinder(SCENES / "still_water.toml", (25, 50), 0.4, steps, C.V0,
                        centre=(0.1, 0.1),
                        sets=["domain.size=[0.2,0.4]", "domain.periodic=[true,true]"])
    meter = MomentumBudget(batch)

    def total():
        active = batch.bodies.active.numpy()
        return meter.water(batch.state.u.numpy(), active) + meter.body()

    start = total()
    for _ in range(steps):
        meter.step()
    change = total() - start
    assert abs(change) > 1e-3 * abs(meter.mass * C.V0)
    assert sum(meter.totals.values()) == pytest.approx(change, rel=1e-9, abs=1e-15)
    assert abs(meter.totals["predictor"]) < 1e-12 * abs(change)


def test_the_reflection_beside_a_free_body_keeps_its_momentum_and_its_coasting():
    """method.projection = reflect with a struck cylinder (the body's velocity reflected with
    the water's): the momentum drift over 2 D of travel at 25 x 50 and the speed left after
    80 coasting steps stay within 10% and 2% of the plain projection's (measured: 31.9% against
    33.7% of m V0; 0.6506 against 0.6564 of V1)."""
    rows = {p: (C.momentum_cylinder(SCENES, 25, sets=[f"method.projection={p}"]),
                C.coasting(SCENES, 0.025, sets=[f"method.projection={p}"]))
            for p in ("project", "reflect")}
    (mom_p, coast_p), (mom_r, coast_r) = rows["project"], rows["reflect"]
    assert 0 < mom_r["value"] < 1.1 * mom_p["value"], (mom_r, mom_p)
    assert coast_r["value"] == pytest.approx(coast_p["value"], rel=0.02)


def test_report_prints_a_table_and_writes_csv_and_png(tmp_path, capsys):
    code = main(["report", "coupling", "--quick", "--cases", "added_mass",
                 "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert code == 0      # --quick does not judge
    assert "added_mass" in text and "order" in text and "not judged (--quick)" in text
    csv = (tmp_path / "coupling.csv").read_text().splitlines()
    assert csv[0].startswith("case,per_diameter,h_mm,value,reference,error,order")
    assert len(csv) == 3 and (tmp_path / "coupling.png").stat().st_size > 1000
    assert main(["report", "coupling", "--cases", "nonsense", "--out", str(tmp_path)]) == 2


def test_report_set_reaches_every_case(tmp_path, capsys):
    """--set KEY=VALUE runs the cases with that scene key: the added mass at 25 per D moves
    with the inactive band, the CSV names the keys, and a key that does not exist is refused
    with the scene's error (exit 2) before anything is written."""
    plain = coupling.run_case("added_mass", 25, "cpu")
    code = main(["report", "coupling", "--quick", "--cases", "added_mass", "--set",
                 "method.inactive_band=0.6", "--out", str(tmp_path)])
    assert code == 0 and "every case with method.inactive_band=0.6" in capsys.readouterr().out
    with open(tmp_path / "coupling.csv", newline="") as f:
        first = next(csv.DictReader(f))
    wide = float(first["value"])
    assert first["sets"] == "method.inactive_band=0.6"
    assert abs(wide / plain["value"] - 1) > 1e-3, (wide, plain["value"])
    bad = tmp_path / "bad"
    assert main(["report", "coupling", "--quick", "--cases", "added_mass", "--set",
                 "method.no_such_key=1", "--out", str(bad)]) == 2
    assert not bad.exists()


def _sine_records(steps_per_cycle: int, cycles=3, amplitude=0.0159, f=5.0):
    """The records of y = -A sin(2 pi f t) as the code writes them: at t_n = n dt the step's
    velocity (y(t_n) - y(t_n-1)) / dt; and the exact velocity and acceleration at t_n-1."""
    dt = 1.0 / (f * steps_per_cycle)
    t = dt * np.arange(cycles * steps_per_cycle + 1)
    w = 2 * np.pi * f
    y = -amplitude * np.sin(w * t)
    v = np.diff(y) / dt
    return t[1:], v, -w * amplitude * np.cos(w * t[:-1]), w * w * amplitude * np.sin(w * t[:-1])


def test_morison_fit_of_a_pure_added_mass_has_no_drag():
    """Potential flow: each step's impulse is the added mass times the change of the body's
    velocity, F_n = -M_a (v_n - v_n-1) / dt. The fit gives C_d = 0 and C_i = M_a / (rho pi
    D^2 / 4) to round-off at 80 steps a cycle (the oscillating scene's at 8 per D), where a
    centred difference of v about t_n (the earlier fit) reads the half step's lag as a
    drag of C_d +0.1."""
    rho, d = 1000.0, 0.02
    t, v, _, _ = _sine_records(80)
    m_a = 1.45 * rho * np.pi * d * d / 4
    f = np.r_[0.0, -m_a * np.diff(v) / np.diff(t)]
    cd, ci = C.morison(t, v, f, rho, d, 0.2)
    assert abs(cd) < 1e-9 and ci == pytest.approx(1.45, rel=1e-12)
    keep = t >= 0.2
    a = np.gradient(v, t)
    basis = np.stack([-0.5 * rho * d * v * np.abs(v), -rho * np.pi * d * d / 4 * a], 1)
    lagged = np.linalg.lstsq(basis[keep], f[keep], rcond=None)[0][0]
    assert 0.05 < lagged < 0.2, lagged


def test_morison_fit_recovers_its_coefficients():
    """A force made of Morison's two terms (C_d 2.09, C_i 1.45) at the steps' starts, and a
    little noise: the fit over t >= 1 cycle gives them back to 1e-3 (400 steps a cycle)."""
    rho, d = 1000.0, 0.02
    t, v, v_exact, a_exact = _sine_records(400)
    f = (-0.5 * rho * d * 2.09 * v_exact * np.abs(v_exact)
         - rho * np.pi * d * d / 4 * 1.45 * a_exact)
    f += 1e-4 * np.abs(f).max() * np.sin(37 * t)
    cd, ci = C.morison(t, v, f, rho, d, 0.2)
    assert cd == pytest.approx(2.09, rel=1e-3) and ci == pytest.approx(1.45, rel=1e-3)


def test_towed_cylinder_at_a_coarse_grid():
    """cylinder_towed_re20 at 4 nodes per diameter (seconds), its 15 D box alone: C_d is
    drag-like, within 15% of 2.05 (measured 1.973, -3.8%; 1.944 in the 20 D box, so 1.906
    extrapolated to an unbounded one)."""
    row = C.towed(SCENES, 4, 20, widths=(1.0,))
    assert row["reference"] == 2.05 and abs(row["error"]) < 0.15
