#!/bin/bash
# session 35 driver, part 2: seed 9 (docs/results/cpu-kd1-kdcar-ap07/prereg.md), after the W = 5 chains
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
L=runs/logs35
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitfor() { while ! grep -q "$1" $L/drive.log; do sleep 20; done; }
S=9
mkdir -p /work/main/runs/curve-s$S /work/main/runs/kdcar20-s$S/checkpoints
for d in curve-s$S kdcar20-s$S; do
  ln -sfn /work/main/runs/curve-s8/cache /work/main/runs/$d/cache
  ln -sfn /work/main/runs/curve-s8/val-cache /work/main/runs/$d/val-cache
  ln -sfn /work/main/runs/$d runs/$d
done
qa() { waitfor "chain s8 done"
  log "start upper-bound+disconet s$S"
  $PY -m v2xsim bench disconet --config cpu $SET --seed $S --jobs 1 --keep-epochs --out runs/curve-s$S > $L/disconet-s$S.log 2>&1
  log "end disconet s$S rc=$?"
  waitfor "end v2vnet s$S"
  log "start score curve s$S"
  $PY benchmarks/val_curve.py disconet@runs/curve-s$S v2vnet@runs/curve-s$S upper-bound@runs/curve-s$S --out /work/main/docs/results/cpu-kd1-val-curves/seed-$S > $L/score-curve-s$S.log 2>&1
  log "end score curve s$S rc=$?"; }
qb() { waitfor "chain s7 done"
  log "start v2vnet s$S"
  $PY -m v2xsim bench v2vnet --config cpu $SET --seed $S --jobs 1 --keep-epochs --out runs/curve-s$S > $L/v2vnet-s$S.log 2>&1
  log "end v2vnet s$S rc=$?"
  while ! grep -q "^disconet epoch\|training disconet\|disconet epoch 1/12" <(tr '\r' '\n' < $L/disconet-s$S.log) 2>/dev/null; do sleep 20; done
  cp /work/main/runs/curve-s$S/checkpoints/upper-bound.pt /work/main/runs/kdcar20-s$S/checkpoints/
  log "start disconet w20 s$S"
  $PY -m v2xsim bench disconet --config cpu $SET --set train.kd_car_weight=20 --seed $S --jobs 1 --keep-epochs --out runs/kdcar20-s$S > $L/disconet-w20-s$S.log 2>&1
  log "end disconet w20 s$S rc=$?"
  log "start score w20 s$S"
  $PY benchmarks/val_curve.py disconet@runs/kdcar20-s$S@train.kd_car_weight=20 --out /work/main/docs/results/cpu-kd1-kdcar-val/w-20-seed-$S > $L/score35-w20-s$S.log 2>&1
  log "end score w20 s$S rc=$?"; }
qa & qb & wait
log "drive35b done"
