#!/bin/bash
# session 36 driver: seed 10 of the val curves (docs/results/cpu-kd1-val-curves/prereg.md)
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
L=runs/logs36
R=/work/main/docs/results/cpu-kd1-val-curves
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitfor() { while ! grep -q "$1" $L/drive.log; do sleep 20; done; }
S=10
mkdir -p /work/main/runs/curve-s$S
ln -sfn /work/main/runs/curve-s8/cache /work/main/runs/curve-s$S/cache
ln -sfn /work/main/runs/curve-s8/val-cache /work/main/runs/curve-s$S/val-cache
ln -sfn /work/main/runs/curve-s$S runs/curve-s$S
qa() {
  log "start upper-bound+disconet s$S"
  $PY -m v2xsim bench disconet --config cpu $SET --seed $S --jobs 1 --keep-epochs --out runs/curve-s$S > $L/disconet-s$S.log 2>&1
  log "end disconet s$S rc=$?"
  waitfor "end v2vnet s$S"
  log "start score curve s$S"
  $PY benchmarks/val_curve.py disconet@runs/curve-s$S v2vnet@runs/curve-s$S upper-bound@runs/curve-s$S --out $R/seed-$S > $L/score-curve-s$S.log 2>&1
  log "end score curve s$S rc=$?"
  $PY benchmarks/val_curve.py disconet@runs/curve-s$S v2vnet@runs/curve-s$S upper-bound@runs/curve-s$S --epochs 12 --average 10,11,12 --out $R/seed-$S-avg > $L/score-avg-s$S.log 2>&1
  log "end score avg s$S rc=$?"; }
qb() {
  log "start v2vnet s$S"
  $PY -m v2xsim bench v2vnet --config cpu $SET --seed $S --jobs 1 --keep-epochs --out runs/curve-s$S > $L/v2vnet-s$S.log 2>&1
  log "end v2vnet s$S rc=$?"
  ln -sfn /work/main/runs/curve-s9 runs/curve-s9
  nice $PY benchmarks/val_curve.py disconet@runs/curve-s9 v2vnet@runs/curve-s9 upper-bound@runs/curve-s9 --epochs 12 --average 10,11,12 --out $R/seed-9-avg > $L/score-avg-s9.log 2>&1
  log "end score avg s9 rc=$?"; }
qa & qb & wait
log "drive36 done"
