#!/bin/bash
# one loop of prereg.md: the seeds given, one network after another, one thread each;
# run from a clone of the prereg's commit (PYTHONPATH=the clone), writing into /work/main/runs
cd /tmp/k62clone
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=/work/main/runs/ties54-s$N; else OUT=/work/main/runs/seeds56-s$N; fi
  echo "=== $(date -u +%T) seed $N discograph"
  PYTHONPATH=/tmp/k62clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench discograph \
    --plugin docs/results/cpu-kdgain62/discograph.py --config cpu --seed $N --jobs 1 \
    --data /work/main/data/v2xsim --out $OUT 2>&1 | tr '\r' '\n' | grep -v "batch/s\|it/s\|step/s\|frame/s"
done
echo "=== $(date -u +%T) done"
