#!/bin/bash
# runs/compress61-heldout-view-sN: seed N's four rows scored on the held-out scenes (session 57)
# and its DiscoNet(16) scored there (hloop.sh)
cd /work/main/runs
for N in 7 8 9 10 11 12 13 14; do
  if [ "$N" -le 10 ]; then S=ties54-s$N; else S=seeds56-s$N; fi
  V=compress61-heldout-view-s$N; mkdir -p $V
  for M in disconet v2vnet when2com-pose-aware lower-bound disconet-16x; do
    ln -sfn ../$S/$M-eval-b973826b $V/$M
  done
done
