#!/bin/bash
# runs/kdgain62-val-view-sN: seed N's DiscoNet, DiscoGraph without KD and V2VNet scored on val
# (vloop.sh; DiscoNet's results also hold the teacher's row)
cd /work/main/runs
for N in 7 8 9 10 11 12 13 14; do
  if [ "$N" -le 10 ]; then S=ties54-s$N; else S=seeds56-s$N; fi
  V=kdgain62-val-view-s$N; mkdir -p $V
  for M in disconet v2vnet discograph; do ln -sfn ../$S/$M-val $V/$M; done
done
