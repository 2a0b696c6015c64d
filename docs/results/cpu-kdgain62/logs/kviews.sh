#!/bin/bash
# runs/kdgain62-view-sN: the folders `v2xsim seeds` reads for seed N (the series' four rows and
# the DiscoGraph without KD)
cd /work/main/runs
for N in 7 8 9 10 11 12 13 14; do
  if [ "$N" -le 10 ]; then S=ties54-s$N; else S=seeds56-s$N; fi
  V=kdgain62-view-s$N; mkdir -p $V
  for M in disconet v2vnet when2com-pose-aware lower-bound discograph; do ln -sfn ../$S/$M $V/$M; done
done
