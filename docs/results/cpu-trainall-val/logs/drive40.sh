#!/bin/bash
# Session 40: the cpu-trainall-val screen (prereg docs/results/cpu-trainall-val/prereg.md), re-run from
# scratch after session 39's machine was shut down mid-run (its runs/ and data/ were lost).
# Runs in the worktree /work/wt-run (code at 5ca5f13; data/ and runs/ linked to /work/main).
set -u
cd /work/wt-run
L=runs/logs40
SET="--set data.train_frame_stride=1 --set data.max_train_frames=8000 --set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
echo "$(date -u +%T) start disconet (teacher, then DiscoNet)" >> $L/drive.log
( time .venv/bin/python -m v2xsim bench disconet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/trainall-s8 ) > $L/disconet-s8.log 2>&1 &
D=$!
until ls runs/trainall-s8/cache/*/index.json >/dev/null 2>&1; do sleep 20; done
echo "$(date -u +%T) cache written; start v2vnet" >> $L/drive.log
( time .venv/bin/python -m v2xsim bench v2vnet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/trainall-s8 ) > $L/v2vnet-s8.log 2>&1 &
V=$!
wait $V; echo "$(date -u +%T) v2vnet done rc=$?" >> $L/drive.log
wait $D; echo "$(date -u +%T) disconet done rc=$?" >> $L/drive.log
AT="@data.train_frame_stride=1@data.max_train_frames=8000@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
( time .venv/bin/python benchmarks/val_curve.py "disconet@runs/trainall-s8$AT" "v2vnet@runs/trainall-s8$AT" \
    "upper-bound@runs/trainall-s8$AT" --epochs 10,11,12 --out /work/main/docs/results/cpu-trainall-val/seed-8 ) > $L/score-curve-s8.log 2>&1
echo "$(date -u +%T) curve done rc=$?" >> $L/drive.log
