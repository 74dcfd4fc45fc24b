#!/usr/bin/env bash
# method.pressure_rows = "sbp" with the batch on the GPU (run in /tmp by session.sh; $OUT
# collects the logs): the SBP projection on a CUDA batch against the same on the CPU device
# (the struck cylinder, a held one under gravity), the bell's step timed on cuda:0 with the
# closed gradient and with SBP, and beside them (one core each) SBP report rows too long for
# this project's 2-core machine, each stopped at LIMIT s.
set -o pipefail
export OPENBLAS_NUM_THREADS=1
LIMIT=${LIMIT:-500}
row() {   # name case grid [width]: a report row as JSON in $OUT/NAME.json
  timeout $LIMIT python3 - "$@" > "$OUT/$1.log" 2>&1 <<'PY'
import json, os, sys
from pathlib import Path
from jellywarp.reports import coupling, coupling_cases as C
name, case, grid = sys.argv[1:4]
if len(sys.argv) > 4:
    re = int(case.removeprefix("towed_re").removesuffix("_sbp"))
    row = C.towed(Path("scenes"), int(grid), re, device="cuda:0", sets=coupling.VARIANTS["_sbp"],
                  widths=(float(sys.argv[4]),))
else:
    row = coupling.run_case(case, int(grid), "cuda:0")
Path(os.environ["OUT"], f"{name}.json").write_text(json.dumps(row, default=float))
print(row)
PY
}
echo "== SBP on cuda:0 against cpu"
timeout 240 python3 - <<'PY' 2>&1 | grep -v "^Module\|^Warp" | tee $OUT/cuda_vs_cpu.log
import time
from pathlib import Path
import numpy as np
from jellywarp.batch import Batch
from jellywarp.body_scene import body_creature
from jellywarp.reports import coupling, coupling_cases as C
from jellywarp.scene import load_scene
SBP = coupling.VARIANTS["_sbp"]
out = {}
for device in ("cpu", "cuda:0"):
    t = time.perf_counter()
    batch = C._cylinder(Path("scenes/still_water.toml"), (50, 50), 0.01, 5, C.V0, SBP,
                        device=device)
    for _ in range(5):
        batch.step()
    struck = (batch.bodies.body.v.numpy().copy(), batch.state.u.numpy()[0].copy(),
              [e["div_near"] for e in batch.sbp.log])
    scene = load_scene(Path("scenes/validation/cylinder_at_rest.toml"),
                       ["domain.resolution=[40,40]", *SBP, "body.position=[0.1013,0.1031]"])
    held = Batch(scene, [body_creature(scene, scene.time.dt, 20)], device)
    for _ in range(20):
        held.step()
    out[device] = (struck, float(np.abs(held.state.u.numpy()[0, :held.N]).max()),
                   float(held.bodies.body.force_wall.numpy()[0]))
    print(device, "struck V", struck[0], "div near", max(struck[2]), "held: max |u|",
          out[device][1], "force", out[device][2], f"{time.perf_counter() - t:.1f} s", flush=True)
(a, ua, _), (b, ub, _) = out["cpu"][0], out["cuda:0"][0]
print("struck: |V cuda - V cpu|", float(abs(a - b).max()), "max |u cuda - u cpu|",
      float(np.abs(ua - ub).max()), "of", float(np.abs(ua).max()))
PY
for spec in ${JOBS:-t40_12a:towed_re40_sbp:12:1.0 t40_12b:towed_re40_sbp:12:1.3333333333333333}; do
  IFS=: read -r name case grid width <<< "$spec"
  row $name $case $grid $width &
done
keys=(--set fluid.viscosity=1e-4 --set method.projection=reflect --set method.inactive_band=0.01
      --set method.remap=mls2_increment --set method.wall_viscosity=extrapolated)
echo "== the bell's step on cuda:0, 100 x 100: closed gradient, then SBP"
timeout 120 python3 -m jellywarp benchmark --scene scenes/aurelia.toml --device cuda:0 --sizes 100 \
  "${keys[@]}" --set method.wall_gradient=closed 2>&1 | grep -v "^Module" \
  | tee $OUT/bench_closed.log
timeout 200 python3 -m jellywarp benchmark --scene scenes/aurelia.toml --device cuda:0 --sizes 100 \
  "${keys[@]}" --set method.pressure_rows=sbp 2>&1 | grep -v "^Module" | tee $OUT/bench_sbp.log
wait
ls -l "$OUT"
