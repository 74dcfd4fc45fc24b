#!/usr/bin/env bash
# Issue 19 on the GPU machine, run in /tmp by session.sh after `source ~/gs/env.sh` (cuDSS);
# REPO is the repository copy; $OUT collects the logs (at most 8 files come back). The most
# telling first: each step is time-boxed, a call cut short keeps the logs written so far.
#   cudss.sh REPO 1   the cudss tests -k cuda; aurelia 100x100 B 1, 64 (cudss, with and without
#                     CUDA graphs) and B 1 with umfpack; aurelia_small B 256; the 4 D box at 1 mm
#   cudss.sh REPO 0   part 1 shortened to about 6 minutes (no umfpack row, no graphs at B 256)
#   cudss.sh REPO 2   aurelia 100x100 B 16; aurelia_small B 1, 16, 64; the 4 D box at h = 1 mm;
#                     cuDSS's explicit batch (nvmath) against its uniform batch (bench_cudss.py)
# The calls (staging in the session's checkout, git-ignored under .gpu/stage: w1/warp.a and
# w2/warp.b, the warp archive re-split at 57,000,000 bytes; gs/gs_core.tar.xz from
# ../shared/gpu/prepare-cudss; jw/, `git archive HEAD` of this tree), chained at once:
#   A carry .gpu/stage/w1 .gpu/umfx: mkdir -p ~/gpu && cp .gpu/stage/w1/warp.a ~/gpu/ &&
#     tar -xJf .gpu/umfx/umf.tar.xz -C ~
#   B carry .gpu/stage/w2 .gpu/stage/gs .gpu/stage/jw: cat ~/gpu/warp.a .gpu/stage/w2/warp.b |
#     xz -d -T0 | tar -x -C ~/gpu && mkdir -p ~/gs && xz -d < .gpu/stage/gs/gs_core.tar.xz |
#     tar -x -C ~/gs && source ~/gs/env.sh && cd .gpu/stage/jw &&
#     bash tools/device/session.sh bash $PWD/tools/device/cudss.sh $PWD 1
#   C carry .gpu/stage/jw: source ~/gs/env.sh && cd .gpu/stage/jw && bash tools/device/session.sh
#     bash $PWD/tools/device/cudss.sh $PWD 2; bash tools/device/session.sh bash
#     $PWD/tools/device/reshape.sh tests $PWD
set -o pipefail
export OPENBLAS_NUM_THREADS=1
repo=$1 part=$2
b() { echo "== $*" | tee -a $OUT/bench$part.log; }
bench() { timeout $1 python3 -m jellywarp benchmark --device cuda:0 "${@:2}" 2>&1 | grep -v "^place:" | tee -a $OUT/bench$part.log; }
conv() {   # the 4 D box at h = 1 mm, one cycle, time-boxed to $1 s
  b "aurelia_converged [400,440], cudss, one cycle (jellywarp run)"
  timeout $1 python3 -m jellywarp run scenes/aurelia_converged.toml --device cuda:0 \
    --set "domain.resolution=[400,440]" --set time.end=1.0 --set solver.name=cudss \
    --out runs/conv 2>&1 | grep -v "^place:" | tail -14 | tee -a $OUT/bench$part.log
}
first_look() {   # time-boxes [s]: $1 the tests, $2 aurelia 100x100 B 1,64, $3 umfpack B 1,
  # $4 aurelia_small B 256 (0: left out), $5 the 1 mm cycle; $6, $7 "--graph" or "" for $2, $4
  echo "== pytest tests/test_cudss.py -k cuda"
  timeout $1 python3 -m pytest -q -p no:cacheprovider tests/test_cudss.py -k cuda 2>&1 \
    | tee $OUT/pytest_cudss.log | tail -15
  b "aurelia 100x100, cudss, B 1,64"
  bench $2 --scene scenes/aurelia.toml --sizes 100 --batch 1,64 --solver cudss $6
  if [ "$3" != 0 ]; then
    b "aurelia 100x100, umfpack (today's), B 1"
    bench $3 --scene scenes/aurelia.toml --sizes 100 --batch 1 --solver umfpack
  fi
  if [ "$4" != 0 ]; then
    b "aurelia_small 50x50, cudss, B 256"
    bench $4 --scene scenes/aurelia_small.toml --sizes 50 --batch 256 --solver cudss $7
  fi
  conv $5
}
case $part in
  00) first_look 80 90 0 0 60 "" ""; exit 0 ;;               # the shortest: about 4 minutes
  0) first_look 100 100 0 70 90 --graph ""; exit 0 ;;        # when little device time is left
  1) first_look 130 110 45 90 120 --graph --graph; exit 0 ;;
esac
b "aurelia 100x100, cudss, B 16"
bench 60 --scene scenes/aurelia.toml --sizes 100 --batch 16 --solver cudss --graph
b "aurelia_small 50x50, cudss, B 1,16,64"
bench 90 --scene scenes/aurelia_small.toml --sizes 50 --batch 1,16,64 --solver cudss --graph
conv 150
nvidia-smi --query-gpu=name,memory.used,memory.total --format=csv | tee -a $OUT/bench$part.log
b "explicit (nvmath) against uniform (raw ubatch) batches: ~/gs/bench_cudss.py, 100x100 MPS Laplacian"
timeout 100 python3 ~/gs/bench_cudss.py --budget 50 --sizes 100 --batches 16,64 --batch-n 100 \
  --mtypes gen --no-scipy --nref 1 2>&1 | tail -25 | tee -a $OUT/bench$part.log
