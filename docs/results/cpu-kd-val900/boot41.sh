#!/bin/bash
# Session 41, added after the reading: the paired bootstrap of K resampling whole scenes, on val (900) and test (220).
set -u
cd /work/main
export OMP_NUM_THREADS=1
AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
for S in "$@"; do
  .venv/bin/python benchmarks/bootstrap_ap.py "disconet@runs/kd-s$S$AT" "disconet@runs/nokd-s$S$AT@train.kd_layers=()" --split val --val-frame-stride 1 --resample scenes > runs/logs41/bootscene-val-s$S.log 2>&1
  .venv/bin/python benchmarks/bootstrap_ap.py "disconet@runs/kd-s$S$AT" "disconet@runs/nokd-s$S$AT@train.kd_layers=()" --split test --resample scenes > runs/logs41/bootscene-test-s$S.log 2>&1
done
echo done "$@" >> runs/logs41/boot.log
