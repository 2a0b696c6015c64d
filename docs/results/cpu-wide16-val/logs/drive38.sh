#!/bin/bash
# session 38 driver: the 2x-width val screen (docs/results/cpu-wide16-val/prereg.md)
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set model.widths=(16,32,64,128,256) --set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
AT="@model.widths=(16,32,64,128,256)"
L=runs/logs38
R=/work/main/docs/results/cpu-wide16-val
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitfor() { while ! grep -q "$1" $L/drive.log; do sleep 20; done; }
qa() {
  log "start upper-bound+disconet s8"
  $PY -m v2xsim bench disconet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/wide16-s8 >> $L/disconet-s8.log 2>&1
  log "end disconet s8 rc=$?"
  waitfor "end v2vnet s8"
  log "start score curve s8"
  $PY benchmarks/val_curve.py "disconet@runs/wide16-s8$AT" "v2vnet@runs/wide16-s8$AT" "upper-bound@runs/wide16-s8$AT" \
      --epochs 10,11,12 --out $R/seed-8 > $L/score-curve-s8.log 2>&1
  log "end score curve s8 rc=$?"; }
qb() {
  log "start v2vnet s8"
  $PY -m v2xsim bench v2vnet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/wide16-s8 >> $L/v2vnet-s8.log 2>&1
  log "end v2vnet s8 rc=$?"; }
qa & qb & wait
log "drive38 done"
