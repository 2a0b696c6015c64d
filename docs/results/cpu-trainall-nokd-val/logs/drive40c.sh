#!/bin/bash
# Session 40: the no-KD follow-up, continued (prereg docs/results/cpu-trainall-nokd-val/prereg.md).
# drive40b.sh's every-frame run stopped at once: runs/trainall-s8 already holds DiscoNet's
# checkpoints (disconet.pt, with KD), so it trains in runs/trainall-nokd-s8, whose cache and
# val-cache are links to runs/trainall-s8's. drive40b.sh's stride-5 run (runs/nokd-s8) goes on;
# this waits for it (PID given) and then scores both.
set -u
cd /work/wt-run
L=runs/logs40
B=$1
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
ALL="--set data.train_frame_stride=1 --set data.max_train_frames=8000"
export OMP_NUM_THREADS=1
echo "$(date -u +%T) start the every-frame no-KD DiscoNet in runs/trainall-nokd-s8" >> $L/drive-b.log
( time .venv/bin/python -m v2xsim bench disconet --config cpu $ALL $F32 --set "train.kd_layers=()" --seed 8 --jobs 1 --keep-epochs --resume --out runs/trainall-nokd-s8 ) > $L/nokd-all-s8.log 2>&1
echo "$(date -u +%T) every-frame no-KD done rc=$?" >> $L/drive-b.log
while kill -0 $B 2>/dev/null; do sleep 20; done
echo "$(date -u +%T) stride-5 no-KD done" >> $L/drive-b.log
AT="@data.train_frame_stride=1@data.max_train_frames=8000@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
AT5="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
D=/work/main/docs/results/cpu-trainall-nokd-val
( time .venv/bin/python benchmarks/val_curve.py "disconet@runs/trainall-nokd-s8$AT@train.kd_layers=()" --epochs 10,11,12 --out $D/every-frame ) > $L/score-nokd-all-s8.log 2>&1 &
( time .venv/bin/python benchmarks/val_curve.py "disconet@runs/nokd-s8$AT5@train.kd_layers=()" --epochs 10,11,12 --out $D/every-5th ) > $L/score-nokd-stride5-s8.log 2>&1 &
wait
echo "$(date -u +%T) curves done" >> $L/drive-b.log
