#!/bin/bash
# exploratory, not pre-registered: the DiscoNet(16) networks of prereg.md scored on the 100
# held-out scenes (data/v2xsim-heldout), as session 57 scored seeds 7-14's other networks
cd /tmp/c61clone
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=/work/main/runs/ties54-s$N; else OUT=/work/main/runs/seeds56-s$N; fi
  echo "=== $(date -u +%T) seed $N disconet-16x on the held-out scenes"
  PYTHONPATH=/tmp/c61clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench disconet-16x \
    --plugin docs/results/cpu-compress61/disconet_16x.py --config cpu --seed $N --jobs 1 \
    --data /work/main/data/v2xsim --out $OUT --eval-data /work/main/data/v2xsim-heldout 2>&1 \
    | tr '\r' '\n' | grep -v "batch/s\|it/s\|step/s\|frame/s\|s/batch"
done
echo "=== $(date -u +%T) done"
