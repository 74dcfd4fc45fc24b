#!/usr/bin/env bash
# Issue 18, item 5 on the GPU machine, run in /tmp by session.sh ($OUT collects the results):
# aurelia_converged at nu = 1e-5 with the reflection, at grids finer than the CPU machine runs,
# one process each (the kernels on cuda:0, the solve on a CPU core). A second call on the
# still-warm machine goes on with each run from its last checkpoint (--resume). Each call stops
# its runs at LIMIT s and copies each run's run.h5 without its frames (attributes and step
# records, what tools/swimmer_study.py reads) to $OUT.
set -o pipefail
export OPENBLAS_NUM_THREADS=1
LIMIT=${LIMIT:-480}
closed=(method.wall_gradient=closed method.remap=mls2_increment method.wall_viscosity=extrapolated)
go() {   # name resolution [more --set values]
  local name=$1 res=$2; shift 2
  local sets=(--set fluid.viscosity=1e-5 --set time.end=10 --set output.frame_interval=1
              --set method.projection=reflect --set solver.name=umfpack_schur
              --set domain.resolution=$res)
  for s in "$@"; do sets+=(--set "$s"); done
  local resume=()
  [ -f runs/$name/checkpoint.npz ] && resume=(--resume runs/$name)
  timeout $LIMIT python3 -m jellywarp run scenes/aurelia_converged.toml --device cuda:0 \
    "${sets[@]}" --out runs/$name "${resume[@]}" --quiet >> $OUT/$name.log 2>&1 &
}
go x08 [500,550] "${closed[@]}"
go x067 [600,660] "${closed[@]}"
go x057 [700,770] "${closed[@]}"
go d067 [600,660]
wait
python3 - <<'PY'
import glob, os, h5py
for path in sorted(glob.glob("runs/*/run.h5")):
    name = path.split("/")[1]
    with h5py.File(path, "r") as src, h5py.File(f"{os.environ['OUT']}/{name}.h5", "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        src.copy("steps", dst)
        print(name, "steps", src.attrs.get("steps"), "stopped", src.attrs.get("stopped"),
              "per cycle", list(src.attrs.get("distance_per_cycle", [])))
PY
tail -n 2 $OUT/*.log
