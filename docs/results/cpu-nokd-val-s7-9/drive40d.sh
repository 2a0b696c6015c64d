#!/bin/bash
# Session 40: DiscoNet without KD at cpu's frames, seeds 7 and 9 (prereg docs/results/cpu-nokd-val-s7-9/prereg.md).
# Runs in the worktree /work/wt-run (code at 5ca5f13; data/ and runs/ linked to /work/main); the
# stride-5 BEV cache and val cache of runs/nokd-s8 are linked into each --out.
set -u
cd /work/wt-run
L=runs/logs40
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
for S in 7 9; do
  mkdir -p runs/nokd-s$S
  [ -e runs/nokd-s$S/cache ] || ln -s ../nokd-s8/cache runs/nokd-s$S/cache
  [ -e runs/nokd-s$S/val-cache ] || ln -s ../nokd-s8/val-cache runs/nokd-s$S/val-cache
  echo "$(date -u +%T) start no-KD seed $S" >> $L/drive-d.log
  ( time .venv/bin/python -m v2xsim bench disconet --config cpu $F32 --set "train.kd_layers=()" --seed $S --jobs 1 --keep-epochs --resume --out runs/nokd-s$S ) > $L/nokd-s$S.log 2>&1 &
done
wait
echo "$(date -u +%T) both trained" >> $L/drive-d.log
AT5="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0@train.kd_layers=()"
for S in 7 9; do
  ( time .venv/bin/python benchmarks/val_curve.py "disconet@runs/nokd-s$S$AT5" --epochs 10,11,12 --out /work/main/docs/results/cpu-nokd-val-s7-9/seed-$S ) > $L/score-nokd-s$S.log 2>&1 &
done
wait
echo "$(date -u +%T) curves done" >> $L/drive-d.log
