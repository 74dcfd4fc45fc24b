#!/usr/bin/env bash
# The GPU measurements of the fluid core, run in /tmp on the device machine by session.sh.
set -o pipefail
echo "== pytest (cpu and cuda:0)"
timeout 150 python3 -m pytest -q -p no:cacheprovider tests/test_kernels.py tests/test_flows.py tests/test_output.py -k "kernels or still_water or uniform or cuda" 2>&1 | tee $OUT/pytest.log | tail -8
echo "== benchmark cuda:0"
timeout 60 python3 -m jellywarp benchmark --scene scenes/cavity.toml --device cuda:0 --sizes 50,100,200 --steps 30 2>&1 | tee $OUT/bench_cuda.log
echo "== taylor_green 100x100 cuda:0"
timeout 45 python3 -m jellywarp run scenes/taylor_green.toml --device cuda:0 --out runs/tg --quiet 2>&1 | tee $OUT/tg_cuda.log
