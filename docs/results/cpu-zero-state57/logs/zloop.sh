#!/bin/bash
cd /work/main
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=runs/ties54-s$N; else OUT=runs/seeds56-s$N; fi
  echo "=== $(date -u +%T) seed $N v2vnet-zero-state"
  OMP_NUM_THREADS=1 .venv/bin/v2xsim bench v2vnet-zero-state --config cpu --seed $N --jobs 1 --out $OUT 2>&1 | tr '\r' '\n' | grep -v "batch/s\|it/s\|step/s"
done
echo "=== $(date -u +%T) done"
