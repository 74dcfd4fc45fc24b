#!/usr/bin/env bash
# Issue 12 on the GPU machine, run in /tmp by session.sh ($OUT collects the results): aurelia in
# a box 4 diameters wide with 2 diameters of water ahead and behind, at 2, 1.33 and 1 mm, the
# numerical suspects at 2 mm and the box widths at 2 mm, all at once (one process each; the
# solve is on the CPU cores, the kernels on the GPU). A second call on the still-warm machine
# goes on with each run from its last cycle (--resume). Each call stops its runs at LIMIT s and
# copies every run's step records to $OUT.
set -o pipefail
export OPENBLAS_NUM_THREADS=1
LIMIT=${LIMIT:-500}
dev=cuda:0
if [ ! -f runs/smoke.ok ]; then
  if timeout 150 python3 -m jellywarp run scenes/aurelia_small.toml --device cuda:0 \
      --set time.end=0.5 --out runs/smoke --quiet > $OUT/smoke.log 2>&1; then
    touch runs/smoke.ok
  else
    echo "cuda:0 failed (see smoke.log): the runs go on the CPU cores"; dev=cpu
  fi
fi
tail -3 $OUT/smoke.log 2>/dev/null
box="domain.size=[0.4,0.44]"
at="bell.position=[0.2,0.2]"
go() {   # name end resolution [more --set values]
  local name=$1 end=$2 res=$3; shift 3
  local sets=(--set time.end=$end --set output.frame_interval=1.0 --set domain.resolution=$res)
  for s in "$@"; do sets+=(--set "$s"); done
  local resume=()
  [ -f runs/$name/checkpoint.npz ] && resume=(--resume runs/$name)
  timeout $LIMIT python3 -m jellywarp run scenes/aurelia.toml --device $dev "${sets[@]}" \
    --out runs/$name "${resume[@]}" --quiet >> $OUT/$name.log 2>&1 &
}
go w4_h2 40 [200,220] $box $at
go w4_h1.33 30 [300,330] $box $at
go w4_h1 30 [400,440] $box $at
go w4_h2_band0.1 40 [200,220] $box $at method.inactive_band=0.1
go w4_h2_band0.6 40 [200,220] $box $at method.inactive_band=0.6
go w4_h2_material 40 [200,220] $box $at bell.wall_tangential=material
go w4_h2_cfl0.25 40 [200,220] $box $at time.cfl=0.25
go w4_h1.33_material 30 [300,330] $box $at bell.wall_tangential=material
go w2_h2 40 [100,220] "domain.size=[0.2,0.44]" "bell.position=[0.1,0.2]"
go w3_h2 40 [150,220] "domain.size=[0.3,0.44]" "bell.position=[0.15,0.2]"
go w6_h2 40 [300,220] "domain.size=[0.6,0.44]" "bell.position=[0.3,0.2]"
sleep 20; nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv; uptime
wait
python3 - <<'PY'
import glob, os, h5py, numpy as np
out = os.environ["OUT"]
for path in sorted(glob.glob("runs/*/run.h5")):
    name = path.split("/")[1]
    try:
        with h5py.File(path, "r") as f:
            steps = {k: f["steps"][k][:] for k in f["steps"]}
            attrs = {k: str(v) for k, v in f.attrs.items() if k in ("scene", "device")}
        np.savez_compressed(f"{out}/steps_{name}.npz", **steps, **attrs)
        t, y = steps["time"], steps["body_y"]
        n = int(np.floor(t[-1] + 1e-9)) if len(t) else 0
        d = np.diff([0.0] + [np.interp(k, t, y) for k in range(1, n + 1)]) * 1e3
        print(f"{name:22s} t {t[-1] if len(t) else 0:6.2f} s  mm/cycle " + " ".join(f"{v:.2f}" for v in d))
    except Exception as err:
        print(name, "unreadable:", err)
PY
