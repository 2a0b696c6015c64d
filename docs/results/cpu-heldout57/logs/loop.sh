#!/bin/bash
# usage: loop.sh SEED... ; scores each seed's networks on the held-out scenes
cd /work/main
for N in "$@"; do
  if [ "$N" -le 10 ]; then OUT=runs/ties54-s$N; else OUT=runs/seeds56-s$N; fi
  for M in disconet v2vnet when2com-pose-aware lower-bound; do
    [ "$N" = 7 ] && [ "$M" = lower-bound ] && continue
    echo "=== $(date -u +%T) seed $N $M"
    OMP_NUM_THREADS=1 .venv/bin/v2xsim bench $M --config cpu --seed $N --jobs 1 --out $OUT --eval-data data/v2xsim-heldout 2>&1 | tr '\r' '\n' | grep -v "batch/s\|it/s" 
  done
done
echo "=== $(date -u +%T) done"
