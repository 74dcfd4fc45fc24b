#!/usr/bin/env bash
# Issue 18, item 5 on the GPU machine, run in /tmp by session.sh ($OUT collects the results):
# aurelia_converged with the reflection and closed + increment + extrapolated, at nu = 1e-5 and
# at water's viscosity, at grids finer than the CPU machine runs, one process each (the kernels
# on $DEVICE, default cuda:0, the solve on a CPU core). A second call on the
# still-warm machine goes on with each run from its last checkpoint (--resume). Each call stops
# its runs at LIMIT s and packs each run's run.h5 without its frames (attributes and step
# records, what tools/swimmer_study.py reads) and its log into $OUT/converge.tgz.
# RUNS: name:viscosity:[nx,ny][:key=value,...], e.g.
#   x2s160:1e-5:[200,220]:bell.steps_per_cycle=160,bell.auto_substeps=false
#   x6:1e-5:[300,330]:domain.size=[0.6,0.66],bell.position=[0.3,0.3]
set -o pipefail
export OPENBLAS_NUM_THREADS=1
LIMIT=${LIMIT:-480}
DEVICE=${DEVICE:-cuda:0}
END=${END:-10}
closed=(method.wall_gradient=closed method.remap=mls2_increment method.wall_viscosity=extrapolated)
go() {   # name viscosity resolution [more --set values]
  local name=$1 nu=$2 res=$3; shift 3
  local sets=(--set fluid.viscosity=$nu --set time.end=$END --set output.frame_interval=1
              --set method.projection=reflect --set solver.name=umfpack_schur
              --set domain.resolution=$res)
  for s in "$@"; do sets+=(--set "$s"); done
  local resume=()
  grep -qs "^wrote runs/$name/run.h5" runs/$name.log && return   # finished in an earlier call
  [ -f runs/$name/checkpoint.npz ] && resume=(--resume runs/$name)
  timeout $LIMIT python3 -m jellywarp run scenes/aurelia_converged.toml --device $DEVICE \
    "${sets[@]}" --out runs/$name "${resume[@]}" --quiet >> runs/$name.log 2>&1 &
}
set -f   # the resolutions are not globs
for run in ${RUNS:-x067:1e-5:[600,660] w067:1e-6:[600,660] x08:1e-5:[500,550] w08:1e-6:[500,550]}; do
  IFS=: read -r name nu res more <<< "$run"     # more: further key=value, comma-separated
  # split at the commas that start a key (a value such as [0.6,0.66] keeps its own)
  mapfile -t extra < <(printf '%s' "$more" | sed 's/,\([a-z]\)/\n\1/g')
  go $name $nu $res "${closed[@]}" "${extra[@]}"
done
set +f
wait
mkdir -p results
python3 - <<'PY'
import glob, h5py
for path in sorted(glob.glob("runs/*/run.h5")):
    name = path.split("/")[1]
    with h5py.File(path, "r") as src, h5py.File(f"results/{name}.h5", "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        src.copy("steps", dst)
        print(name, "steps", src.attrs.get("steps"), "stopped", src.attrs.get("stopped"),
              "per cycle", list(src.attrs.get("distance_per_cycle", [])))
PY
cp runs/*.log results/
tail -n 2 results/*.log
tar -czf $OUT/converge.tgz results   # one file: only a few files come back from $OUT
