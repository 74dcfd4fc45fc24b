#!/usr/bin/env bash
# Issue 18 on the GPU machine, run in /tmp by session.sh after `source ~/gs/env.sh` (cuDSS):
# the swimmer study's finest grids at nu = 1e-5 (scenes/aurelia_converged.toml, the 4 D box)
# with the closed wall gradient, the increment remap and the reflection, eq. 9 on the device
# (solver.name = cudss), one process a grid. Each run is time-boxed to LIMIT s; a later call
# on the still-warm machine goes on from its last frame (one a cycle). Every run's log and
# run.h5 go to $OUT.  usage: converge.sh NAME=[NX,NY] ...   e.g. h08=[500,550] h067=[600,660]
set -o pipefail
export OPENBLAS_NUM_THREADS=1
LIMIT=${LIMIT:-480}
if [ ! -f runs/smoke.ok ]; then
  timeout 120 python3 -m jellywarp run scenes/aurelia_small.toml --device cuda:0 \
    --set time.end=0.2 --set solver.name=cudss --set method.wall_gradient=closed \
    --set method.remap=mls2_increment --out runs/smoke --quiet > $OUT/smoke.log 2>&1 \
    && touch runs/smoke.ok
  tail -4 $OUT/smoke.log
  [ -f runs/smoke.ok ] || exit 1
fi
for spec in "$@"; do
  name=${spec%%=*} res=${spec#*=}
  sets=(--set fluid.viscosity=1e-5 --set time.end=10 --set output.frame_interval=1.0
        --set "domain.resolution=$res" --set method.projection=reflect
        --set method.wall_gradient=closed --set method.remap=mls2_increment --set solver.name=cudss)
  where=(--out runs/$name)
  [ -f runs/$name/checkpoint.npz ] && where=(--resume runs/$name)
  timeout $LIMIT python3 -m jellywarp run scenes/aurelia_converged.toml --device cuda:0 \
    "${sets[@]}" "${where[@]}" --quiet >> $OUT/$name.log 2>&1 &
done
sleep 30; nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader; uptime
wait
for spec in "$@"; do
  name=${spec%%=*}
  cp runs/$name/run.h5 $OUT/$name.h5 2>/dev/null
  python3 - runs/$name/run.h5 <<'PY'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r") as f:
    t, y = f["steps/time"][:], f["steps/body_y"][:]
n = int(np.floor(t[-1] + 1e-9)) if len(t) else 0
d = np.diff([0.0] + [np.interp(k, t, y) for k in range(1, n + 1)]) * 1e3
print(sys.argv[1], f"t {t[-1] if len(t) else 0:.2f} s, steps {len(t)}, mm/cycle",
      " ".join(f"{v:.3f}" for v in d))
PY
done
