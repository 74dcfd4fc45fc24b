#!/usr/bin/env bash
# Issue 17 on the GPU machine, run in /tmp by session.sh ($OUT collects the logs).
#   reshape.sh tests REPO   every test that takes a device on cuda:0 (the batched solver's too),
#                           and aurelia_small's two cycles on cuda:0 against the CPU
#   reshape.sh bench REPO   the benchmark of the step before the reshape (fe2d1bf, exported to
#                           REPO/.gpu/old with its kernels/ linked in) against the new, on
#                           cuda:0, interleaved old, new, old, new
set -o pipefail
export OPENBLAS_NUM_THREADS=1   # UMFPACK's fronts are small: one BLAS thread is fastest
what=$1 repo=$2
if [ "$what" = tests ]; then
  echo "== pytest: the device tests on cuda:0"
  timeout 300 python3 -m pytest -q -p no:cacheprovider tests/test_kernels.py tests/test_flows.py \
    tests/test_output.py tests/test_bell_kernels.py tests/test_body.py tests/test_swim.py \
    tests/test_batch.py tests/test_solvers.py -k "cuda" 2>&1 | tee $OUT/pytest_cuda.log | tail -8
  echo "== aurelia_small, two cycles: cuda:0 against cpu"
  timeout 90 python3 -m jellywarp run scenes/aurelia_small.toml --device cuda:0 --out runs/as_cuda \
    --quiet > $OUT/as_cuda.log 2>&1
  timeout 90 python3 -m jellywarp run scenes/aurelia_small.toml --device cpu --out runs/as_cpu \
    --quiet > $OUT/as_cpu.log 2>&1
  python3 - <<'PY' 2>&1 | tee $OUT/cpu_cuda.log
import h5py, numpy as np
a, b = h5py.File("runs/as_cpu/run.h5", "r"), h5py.File("runs/as_cuda/run.h5", "r")
da, db = a.attrs["distance"], b.attrs["distance"]
print(f"distance cpu {da!r} cuda {db!r} relative difference {abs(da - db) / abs(da):.3e}")
print("worst solver residual cpu", a.attrs["max_solver_residual"], "cuda",
      b.attrs["max_solver_residual"])
u, v = a["frames/fluid/u"][-1], b["frames/fluid/u"][-1]
print(f"last frame: max |u_cpu - u_cuda| {np.abs(u - v).max():.3e} m/s of max |u| "
      f"{np.abs(u).max():.3e}")
PY
  exit 0
fi
old=$repo/.gpu/old
ln -sfn ../kernels "$old/jellywarp/kernels"
new_path=$PYTHONPATH
for k in 1 2 3; do
  for side in old new; do
    if [ $side = old ]; then dir=$old path=$HOME/gpu:$old:$HOME/umf/site
    else dir=/tmp path=$new_path; fi
    echo "== run $k $side"
    (cd "$dir" && PYTHONPATH=$path timeout 150 python3 -m jellywarp benchmark \
      --scene scenes/aurelia.toml --device cuda:0 --sizes 50 --batch 1,16 2>&1 \
      | tee -a $OUT/bench_$side.log | grep -E "^ +50x50")
  done
done
