#!/bin/bash
# Session 42: seed 10's networks for the held-out reading (docs/results/cpu-heldout/prereg.md, addendum).
# Chain A: teacher + DiscoNet, then the DiscoGraph without KD. Chain B: after V2VNet seed 8, score seed 8, then V2VNet seed 10, then score seed 10.
set -u
cd /work/wt-run
L=runs/logs42
F32="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
export OMP_NUM_THREADS=1
S=10
(
  echo "$(date -u +%T) start disconet seed $S" >> $L/drive.log
  ( time .venv/bin/python -m v2xsim bench disconet --config cpu $F32 --seed $S --jobs 1 --keep-epochs --resume --out runs/kd-s$S ) > $L/disconet-s$S.log 2>&1
  rc=$?
  echo "$(date -u +%T) disconet seed $S ended rc=$rc" >> $L/drive.log
  ( time .venv/bin/python -m v2xsim bench disconet --config cpu $F32 --set "train.kd_layers=()" --seed $S --jobs 1 --keep-epochs --resume --out runs/nokd-s$S ) > $L/nokd-s$S.log 2>&1
  rc=$?
  echo "$(date -u +%T) nokd seed $S ended rc=$rc" >> $L/drive.log
) &
A=$!
(
  until grep -q "v2vnet seed 8 ended" $L/drive.log; do sleep 30; done
  /work/main/runs/score42.sh 8
  echo "$(date -u +%T) start v2vnet seed $S" >> $L/drive.log
  ( time .venv/bin/python -m v2xsim bench v2vnet --config cpu $F32 --seed $S --jobs 1 --keep-epochs --resume --out runs/kd-s$S ) > $L/v2vnet-s$S.log 2>&1
  rc=$?
  echo "$(date -u +%T) v2vnet seed $S ended rc=$rc" >> $L/drive.log
) &
B=$!
wait $A $B
/work/main/runs/score42.sh $S
