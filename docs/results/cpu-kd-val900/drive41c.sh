#!/bin/bash
# Session 41: V2VNet on seeds 7 and 9 side by side (prereg addendum, docs/results/cpu-kd-val900/prereg.md).
set -u
cd /work/wt-run
L=runs/logs41
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
for S in 7 9; do
  (
    echo "$(date -u +%T) start v2vnet seed $S" >> $L/drive.log
    ( time .venv/bin/python -m v2xsim bench v2vnet --config cpu $F32 --seed $S --jobs 1 --keep-epochs --resume --out runs/kd-s$S ) > $L/v2vnet-s$S.log 2>&1
    rc=$?
    echo "$(date -u +%T) v2vnet seed $S ended rc=$rc" >> $L/drive.log
    AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
    cd /work/main
    ( time .venv/bin/python benchmarks/val_curve.py "v2vnet@runs/kd-s$S$AT" --epochs 10,11,12 --val-frame-stride 1 --out docs/results/cpu-kd-val900/v2vnet-seed-$S ) > $L/score-v2vnet-s$S.log 2>&1
    ( time .venv/bin/python benchmarks/val_curve.py "v2vnet@runs/kd-s$S$AT" --epochs 12 ) > $L/score180-v2vnet-s$S.log 2>&1
    ( time .venv/bin/python benchmarks/bootstrap_ap.py "disconet@runs/kd-s$S$AT" "v2vnet@runs/kd-s$S$AT" --resample scenes ) > $L/bootscene-test-dv-s$S.log 2>&1
    echo "$(date -u +%T) v2vnet seed $S scored" >> $L/drive.log
  ) &
done
wait
