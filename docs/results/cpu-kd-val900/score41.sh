#!/bin/bash
# Session 41: score seed $1's DiscoNet and teacher on all 900 val frames once its training ended
# (prereg docs/results/cpu-kd-val900/prereg.md); then the 180-frame check and the paired bootstrap of K.
set -u
S=$1
cd /work/main
L=runs/logs41
R=docs/results/cpu-kd-val900
export OMP_NUM_THREADS=1
until grep -q "seed $S ended" $L/drive.log; do sleep 30; done
AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
AT5="$AT@train.kd_layers=()"
echo "$(date -u +%T) scoring seed $S" >> $L/score.log
( time .venv/bin/python benchmarks/val_curve.py "disconet@runs/kd-s$S$AT" "upper-bound@runs/kd-s$S$AT" --epochs 10,11,12 --val-frame-stride 1 --out $R/seed-$S ) > $L/score-s$S.log 2>&1
( time .venv/bin/python benchmarks/val_curve.py "disconet@runs/kd-s$S$AT" "upper-bound@runs/kd-s$S$AT" --epochs 12 ) > $L/score180-s$S.log 2>&1
( time .venv/bin/python benchmarks/bootstrap_ap.py "disconet@runs/kd-s$S$AT" "disconet@runs/nokd-s$S$AT5" --split val --val-frame-stride 1 ) > $L/bootstrap-s$S.log 2>&1
echo "$(date -u +%T) scored seed $S" >> $L/score.log
