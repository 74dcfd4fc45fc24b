#!/usr/bin/env bash
# On the GPU machine, through session.sh: method.pressure_rows = fit on CUDA. Its tests (the
# Archimedes case runs on cuda:0 too), the added mass on cuda:0 at 12.5-100 per D, and the
# step's time by phase against the cut rows (aurelia, the band 0.01, UMFPACK's Schur solve).
set -uo pipefail
python3 -m pytest -q tests/test_wall_fit.py 2>&1 | tail -3
python3 - <<'PY'
from pathlib import Path
from jellywarp.reports import coupling_cases as cc
for n in (50, 100, 200, 400):
    r = cc.added_mass(Path("scenes"), n, device="cuda:0",
                      sets=["method.pressure_rows=fit", "method.inactive_band=0.01"])
    print(f"added mass, fit rows, cuda:0, {2 * cc.R * n / cc.BOX:.1f} per D: "
          f"{r['error']:+.6e} ({r['seconds']:.1f} s)")
PY
for rows in cut fit; do
    cp scenes/aurelia.toml /tmp/aurelia_$rows.toml
    printf '[method]\npressure_rows = "%s"\ninactive_band = 0.01\n' "$rows" >> /tmp/aurelia_$rows.toml
    echo "== benchmark, pressure_rows = $rows"
    timeout 200 python3 -m jellywarp benchmark --scene /tmp/aurelia_$rows.toml --device cuda:0 \
        --sizes ${SIZES:-100,150} --solver umfpack_schur
done
