#!/bin/bash
# session 37 driver: the 18-epoch val screen (docs/results/cpu-long18-val/prereg.md)
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.epochs=18 --set train.milestones=(14,) --set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
AT="@train.epochs=18@train.milestones=(14,)"
L=runs/logs37
R=/work/main/docs/results/cpu-long18-val
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitfor() { while ! grep -q "$1" $L/drive.log; do sleep 20; done; }
qa() {
  log "start upper-bound+disconet s8"
  $PY -m v2xsim bench disconet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/long18-s8 > $L/disconet-s8.log 2>&1
  log "end disconet s8 rc=$?"
  waitfor "end v2vnet s8"
  log "start score curve s8"
  $PY benchmarks/val_curve.py "disconet@runs/long18-s8$AT" "v2vnet@runs/long18-s8$AT" "upper-bound@runs/long18-s8$AT" \
      --epochs 10,11,12,13,14,15,16,17,18 --out $R/seed-8 > $L/score-curve-s8.log 2>&1
  log "end score curve s8 rc=$?"; }
qb() {
  log "start v2vnet s8"
  $PY -m v2xsim bench v2vnet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/long18-s8 > $L/v2vnet-s8.log 2>&1
  log "end v2vnet s8 rc=$?"
  log "start v2vnet s7 (speculative, for a replication)"
  nice $PY -m v2xsim bench v2vnet --config cpu $SET --seed 7 --jobs 1 --keep-epochs --resume --out runs/long18-s7 > $L/v2vnet-s7.log 2>&1
  log "end v2vnet s7 rc=$?"; }
qa & qb & wait
log "drive37 done"
