#!/usr/bin/env bash
# Issue 18 on the GPU machine's cores, run in /tmp by session.sh ($OUT collects the results):
# `report coupling` cases with method.pressure_rows = "sbp" (jellywarp.sbp: the projection on
# the host, one core a process; the rest of the step on $DEVICE, default cuda:0), one process
# per case and grid (and per box width of a towed case), all at once, each stopped at LIMIT s.
# Each writes $OUT/NAME.json: its report row, or nothing when it ran out of time.
# JOBS: name:case:grid[:width], e.g. t20_8a:towed_re20_sbp:8:1.0; SWIM: the bell's first cycle
# (nu = 1e-4, 20 cm box) at these n x n, its log in $OUT/swimN.log.
set -o pipefail
export OPENBLAS_NUM_THREADS=1
LIMIT=${LIMIT:-540}
DEVICE=${DEVICE:-cuda:0}
job() {   # name case grid [width]
  timeout $LIMIT python3 - "$@" > "$OUT/$1.log" 2>&1 <<'PY'
import json, os, sys
from pathlib import Path
from jellywarp.reports import coupling, coupling_cases as C
name, case, grid = sys.argv[1:4]
device = os.environ.get("DEVICE", "cuda:0")
grid = float(grid) if case.startswith("coasting") else int(grid)
if len(sys.argv) > 4:        # one box width of a towed case
    base = case.removesuffix("_sbp")
    row = C.towed(Path("scenes"), grid, int(base.removeprefix("towed_re")), device=device,
                  sets=coupling.VARIANTS["_sbp"], widths=(float(sys.argv[4]),))
else:
    row = coupling.run_case(case, grid, device)
Path(os.environ["OUT"], f"{name}.json").write_text(json.dumps(row, default=float))
print(row)
PY
}
export DEVICE
job warm divergence_cylinder_sbp 25          # compiles the kernels once for the others
for spec in ${JOBS:-t20_8a:towed_re20_sbp:8:1.0 t20_8b:towed_re20_sbp:8:1.3333333333333333
                    t40_8a:towed_re40_sbp:8:1.0 t40_8b:towed_re40_sbp:8:1.3333333333333333
                    t20_6a:towed_re20_sbp:6:1.0 t20_6b:towed_re20_sbp:6:1.3333333333333333
                    t40_6a:towed_re40_sbp:6:1.0 t40_6b:towed_re40_sbp:6:1.3333333333333333
                    osc16:oscillating_sbp:16 osc12:oscillating_sbp:12
                    mom50:momentum_cylinder_sbp:50 mom100:momentum_cylinder_sbp:100
                    div50:divergence_cylinder_sbp:50 div100:divergence_cylinder_sbp:100
                    coast3:coasting_sbp:0.00625}; do
  IFS=: read -r name case grid width <<< "$spec"
  job $name $case $grid $width &
done
swim=(--set fluid.viscosity=1e-4 --set time.end=1 --set method.projection=reflect
      --set method.pressure_rows=sbp --set method.inactive_band=0.01
      --set method.remap=mls2_increment --set method.wall_viscosity=extrapolated)
for n in ${SWIM:-100}; do    # the bell's first cycle in the 20 cm box at n x n nodes
  timeout $LIMIT python3 -m jellywarp run scenes/aurelia.toml --device $DEVICE "${swim[@]}" \
    --set domain.resolution=[$n,$n] --out runs/swim$n > "$OUT/swim$n.log" 2>&1 &
done
wait
ls -l "$OUT"
