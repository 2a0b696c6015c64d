#!/bin/bash
# runs/kdgain62-heldout-view-sN: the held-out results of the series' rows for seed N
cd /work/main/runs
for N in 7 8 9 10 11 12 13 14; do
  if [ "$N" -le 10 ]; then S=ties54-s$N; else S=seeds56-s$N; fi
  V=kdgain62-heldout-view-s$N; mkdir -p $V
  for M in disconet v2vnet when2com-pose-aware lower-bound discograph; do
    ln -sfn ../$S/$M-eval-b973826b $V/$M
  done
done
