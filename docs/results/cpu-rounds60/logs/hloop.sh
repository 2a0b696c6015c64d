#!/bin/bash
# exploratory, not pre-registered: the one-round V2VNets of prereg.md scored on the 100 held-out
# scenes (data/v2xsim-heldout), as session 57 scored seeds 7-14's other networks
cd /work/main
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=runs/ties54-s$N; else OUT=runs/seeds56-s$N; fi
  echo "=== $(date -u +%T) seed $N v2vnet-1-round on the held-out scenes"
  OMP_NUM_THREADS=1 .venv/bin/v2xsim bench v2vnet-1-round \
    --plugin docs/results/cpu-rounds60/v2vnet_one_round.py --config cpu --seed $N --jobs 1 \
    --out $OUT --eval-data data/v2xsim-heldout 2>&1 | tr '\r' '\n' | grep -v "batch/s\|it/s\|step/s\|frame/s\|s/batch"
done
echo "=== $(date -u +%T) done"
