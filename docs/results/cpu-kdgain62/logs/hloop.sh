#!/bin/bash
# the secondary reading of prereg.md: the DiscoGraph-without-KD networks scored on the 100
# held-out scenes (data/v2xsim-heldout), as session 57 scored seeds 7-14's other networks
cd /tmp/k62clone
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=/work/main/runs/ties54-s$N; else OUT=/work/main/runs/seeds56-s$N; fi
  echo "=== $(date -u +%T) seed $N discograph on the held-out scenes"
  PYTHONPATH=/tmp/k62clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench discograph \
    --plugin docs/results/cpu-kdgain62/discograph.py --config cpu --seed $N --jobs 1 \
    --data /work/main/data/v2xsim --out $OUT --eval-data /work/main/data/v2xsim-heldout 2>&1 \
    | tr '\r' '\n' | grep -v "batch/s\|it/s\|step/s\|frame/s\|s/batch"
done
echo "=== $(date -u +%T) done"
