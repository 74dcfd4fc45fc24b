#!/usr/bin/env bash
# On the GPU machine, through session.sh: aurelia's first cycle at nu = 1e-4 in the 20 cm box
# (the band 0.01, the reflection, the extrapolated wall viscosity, UMFPACK's Schur solve) on
# cuda:0, one run per "NAME:N:KEY=VALUE,..." in $RUNS, all at once; prints each run's distance
# line. The extra keys pick the wall treatment and the remap (e.g. method.wall_gradient=closed,
# method.remap=mls2_increment; the fit rows take the plain remap). A run with a checkpoint (a call
# on the still-warm machine) goes on from it (--resume).
set -uo pipefail
export OPENBLAS_NUM_THREADS=1
for spec in $RUNS; do
    IFS=: read -r name n keys <<< "$spec"
    sets=()
    for kv in ${keys//,/ }; do sets+=(--set "$kv"); done
    resume=()
    [ -f /tmp/runs/$name/checkpoint.npz ] && resume=(--resume /tmp/runs/$name)
    timeout ${LIMIT:-500} python3 -m jellywarp run scenes/aurelia.toml --device cuda:0 \
        --set fluid.viscosity=1e-4 --set time.end=1 --set "domain.resolution=[$n,$n]" --set method.inactive_band=0.01 \
        --set solver.name=umfpack_schur --set method.projection=reflect \
        --set method.wall_viscosity=extrapolated \
        "${sets[@]}" --out /tmp/runs/$name "${resume[@]}" --quiet >> /tmp/runs/$name.log 2>&1 &
done
wait
for spec in $RUNS; do
    name=${spec%%:*}
    echo "$name: $(grep -o 'with D [0-9.e-]* m' /tmp/runs/$name.log) $(tail -1 /tmp/runs/$name.log)"
    grep -i 'error\|fault' /tmp/runs/$name.log | head -3
done
