#!/bin/bash
# Session 41: teacher + DiscoNet at lambda_kd 1, stride 5, seeds 7 and 9 side by side, then 8
# (prereg docs/results/cpu-kd-val900/prereg.md). Runs in /work/wt-run; caches of runs/nokd-s8 linked.
set -u
cd /work/wt-run
L=runs/logs41
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
train() {
  S=$1
  mkdir -p runs/kd-s$S
  [ -e runs/kd-s$S/cache ] || ln -s ../nokd-s8/cache runs/kd-s$S/cache
  [ -e runs/kd-s$S/val-cache ] || ln -s ../nokd-s8/val-cache runs/kd-s$S/val-cache
  echo "$(date -u +%T) start seed $S" >> $L/drive.log
  ( time .venv/bin/python -m v2xsim bench disconet --config cpu $F32 --seed $S --jobs 1 --keep-epochs --resume --out runs/kd-s$S ) > $L/kd-s$S.log 2>&1
  rc=$?
  echo "$(date -u +%T) seed $S ended rc=$rc" >> $L/drive.log
}
train 7 &
train 9 &
wait
train 8
