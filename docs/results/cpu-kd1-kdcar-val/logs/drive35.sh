#!/bin/bash
# session 35 driver: kd_car_weight W in {20, 5} on seeds 8 and 7, float32 of the bf16 schedule on a Zen 3
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
L=runs/logs35
D=/work/main/docs/results/cpu-kd1-kdcar-val
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
arm() { W=$1; S=$2
  log "start disconet w$W s$S"
  $PY -m v2xsim bench disconet --config cpu $SET --set train.kd_car_weight=$W --seed $S --jobs 1 --keep-epochs --out runs/kdcar$W-s$S > $L/disconet-w$W-s$S.log 2>&1
  log "end disconet w$W s$S rc=$?"
  log "start score w$W s$S"
  $PY benchmarks/val_curve.py disconet@runs/kdcar$W-s$S --out $D/w-$W-seed-$S > $L/score-w$W-s$S.log 2>&1
  log "end score w$W s$S rc=$?"; }
chain() { for W in 20 5; do arm $W $1; done; log "chain s$1 done"; }
chain 8 & chain 7 & wait
