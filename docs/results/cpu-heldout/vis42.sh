#!/bin/bash
# Session 42, descriptive (not in the prereg's reading): AP by who sees the car on the held-out set, seed 9, once a core is free.
set -u
cd /work/main
export OMP_NUM_THREADS=1
L=runs/logs42
until grep -q "v2vnet seed 10 ended" $L/drive.log; do sleep 20; done
AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
S=9
echo "$(date -u +%T) start visibility seed $S" >> $L/score.log
( time .venv/bin/python benchmarks/ap_by_visibility.py "upper-bound@runs/kd-s$S$AT" "disconet@runs/kd-s$S$AT" "disconet@runs/nokd-s$S$AT@train.kd_layers=()" "v2vnet@runs/kd-s$S$AT" --eval-data data/v2xsim-heldout ) > $L/visibility-heldout-s$S.log 2>&1
rc=$?
echo "$(date -u +%T) visibility seed $S rc=$rc" >> $L/score.log
