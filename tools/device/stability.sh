#!/usr/bin/env bash
# Issue 11 on the GPU machine, run in /tmp by session.sh ($OUT collects the logs): the stability
# catalogue on cuda:0, and every test that takes a device on cpu and cuda:0.
set -o pipefail
export OPENBLAS_NUM_THREADS=1
echo "== report stability --device cuda:0"
timeout 240 python3 -m jellywarp report stability --device cuda:0 --out /tmp/runs/stability_cuda \
  2>&1 | tee $OUT/stability_cuda.log | tail -26
cp /tmp/runs/stability_cuda/stability.txt /tmp/runs/stability_cuda/stability.csv $OUT/ 2>/dev/null
echo "== pytest: the device tests on cpu and cuda:0"
timeout 280 python3 -m pytest -q -p no:cacheprovider tests/test_kernels.py tests/test_flows.py \
  tests/test_output.py tests/test_bell_kernels.py tests/test_body.py tests/test_swim.py \
  tests/test_batch.py -k "cuda" 2>&1 | tee $OUT/pytest_cuda.log | tail -8
