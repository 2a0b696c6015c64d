#!/bin/bash
# Session 42: V2VNet seed 8 (reproduces session 34's float32 draw), for the held-out scoring.
set -u
cd /work/wt-run
L=runs/logs42
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
S=8
echo "$(date -u +%T) start v2vnet seed $S" >> $L/drive.log
( time .venv/bin/python -m v2xsim bench v2vnet --config cpu $F32 --seed $S --jobs 1 --keep-epochs --resume --out runs/kd-s$S ) > $L/v2vnet-s$S.log 2>&1
rc=$?
echo "$(date -u +%T) v2vnet seed $S ended rc=$rc" >> $L/drive.log
