#!/bin/bash
# exploratory, not pre-registered: the series' DiscoNet and DiscoGraph-without-KD networks scored on
# the val split (cpu's every 5th key frame: 180 frames), where session 29 chose lambda_kd 1
cd /tmp/k62v
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=/work/main/runs/ties54-s$N; else OUT=/work/main/runs/seeds56-s$N; fi
  for M in ${METHODS:-discograph disconet}; do
    echo "=== $(date -u +%T) seed $N $M on val"
    PYTHONPATH=/tmp/k62v OMP_NUM_THREADS=1 .venv/bin/v2xsim bench $M \
      --plugin docs/results/cpu-kdgain62/discograph.py --config cpu --seed $N --jobs 1 \
      --data /work/main/data/v2xsim --out $OUT --eval-split val 2>&1 \
      | tr '\r' '\n' | grep -v "batch/s\|it/s\|step/s\|frame/s\|s/batch"
  done
done
echo "=== $(date -u +%T) done"
