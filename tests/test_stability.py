"""The stability catalogue (scenes/stability/): every case gives the verdict its comment names,
a refusal names the key, a stop names the step and the quantity; the report's outputs."""

import csv
import re
import shutil
from pathlib import Path

import pytest

from jellywarp.cli import main
from jellywarp.reports import judge, stability_cases

CATALOGUE = Path(__file__).resolve().parent.parent / "scenes" / "stability"
CASES = stability_cases(CATALOGUE)


def test_the_catalogue_holds_at_least_fifteen_cases_and_every_verdict():
    verdicts = [c["expected"] for c in CASES]
    assert len(CASES) >= 15
    assert {"stable", "stopped", "refused"} == set(verdicts)


@pytest.mark.parametrize("case", CASES, ids=[c["path"].stem for c in CASES])
def test_each_case_gives_the_verdict_its_comment_names(case):
    row = judge(case["path"])
    assert row["verdict"] == case["expected"], row["cause"]
    if row["verdict"] == "refused":
        assert re.search(r"\b[a-z]+\.[a-z_]+\b", row["cause"]), row["cause"]   # the key
    elif row["verdict"] == "stopped":
        assert re.match(r"step \d+, t = ", row["cause"]), row["cause"]
    else:
        assert row["cause"] == "" and row["steps"] > 0


def test_the_report_writes_its_table_csv_and_png(tmp_path, capsys):
    folder = tmp_path / "cases"
    folder.mkdir()
    for name in ("grid_8x8", "lid_100_m_per_s", "stroke_folds"):
        shutil.copy(CATALOGUE / f"{name}.toml", folder)
    out = tmp_path / "out"
    assert main(["report", "stability", "--scenes", str(folder), "--out", str(out)]) == 0
    assert "3 of 3 cases gave the verdict they expect" in capsys.readouterr().out
    rows = list(csv.DictReader(open(out / "stability.csv")))
    assert [r["verdict"] for r in rows] == ["stable", "stopped", "refused"]
    assert (out / "stability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "residual" in (out / "stability.txt").read_text()
