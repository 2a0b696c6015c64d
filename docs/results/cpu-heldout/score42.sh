#!/bin/bash
# Session 42: the held-out reading (docs/results/cpu-heldout/prereg.md), one seed after another.
set -u
cd /work/main
export OMP_NUM_THREADS=1
L=runs/logs42
AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
for S in "$@"; do
  echo "$(date -u +%T) score seed $S" >> $L/score.log
  ( time .venv/bin/python benchmarks/bootstrap_ap.py "upper-bound@runs/kd-s$S$AT" "disconet@runs/kd-s$S$AT" "disconet@runs/nokd-s$S$AT@train.kd_layers=()" "v2vnet@runs/kd-s$S$AT" --eval-data data/v2xsim-heldout --resample frames scenes --pairs all ) > $L/heldout-s$S.log 2>&1
  rc=$?
  echo "$(date -u +%T) seed $S rc=$rc" >> $L/score.log
done
