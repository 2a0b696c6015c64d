#!/bin/bash
# Session 41: seed 8's teacher + DiscoNet beside seeds 7 and 9 (drive41.sh stopped before its
# sequential seed 8, so that the three chains share the two cores and all finish sooner).
set -u
cd /work/wt-run
L=runs/logs41
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
S=8
mkdir -p runs/kd-s$S
[ -e runs/kd-s$S/cache ] || ln -s ../nokd-s8/cache runs/kd-s$S/cache
[ -e runs/kd-s$S/val-cache ] || ln -s ../nokd-s8/val-cache runs/kd-s$S/val-cache
echo "$(date -u +%T) start seed $S" >> $L/drive.log
( time .venv/bin/python -m v2xsim bench disconet --config cpu $F32 --seed $S --jobs 1 --keep-epochs --resume --out runs/kd-s$S ) > $L/kd-s$S.log 2>&1
rc=$?
echo "$(date -u +%T) seed $S ended rc=$rc" >> $L/drive.log
