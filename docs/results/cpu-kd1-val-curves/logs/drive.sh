#!/bin/bash
# session 34 driver: seeds 8 7 9 10, float32 on a Zen 3 with the bf16 schedule's steps and lambda_kd
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
L=runs/logs
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
prep() { mkdir -p runs/curve-s$1; [ "$1" = 8 ] && return; ln -sfn /work/main/runs/curve-s8/cache runs/curve-s$1/cache; ln -sfn /work/main/runs/curve-s8/val-cache runs/curve-s$1/val-cache; }
disco() { prep $1; log "start disconet s$1"; $PY -m v2xsim bench disconet --config cpu $SET --seed $1 --jobs 1 --keep-epochs --out runs/curve-s$1 > $L/disconet-s$1.log 2>&1; log "end disconet s$1 rc=$?"; touch $L/done-disconet-s$1; }
v2v() { prep $1; log "start v2vnet s$1"; $PY -m v2xsim bench v2vnet --config cpu $SET --seed $1 --jobs 1 --keep-epochs --out runs/curve-s$1 > $L/v2vnet-s$1.log 2>&1; log "end v2vnet s$1 rc=$?"; }
score() { while [ ! -e $L/done-disconet-s$1 ]; do sleep 20; done
  D=/work/main/docs/results/cpu-kd1-val-curves
  log "start score s$1"; $PY benchmarks/val_curve.py disconet@runs/curve-s$1 v2vnet@runs/curve-s$1 upper-bound@runs/curve-s$1 --out $D/seed-$1 > $L/score-s$1.log 2>&1; log "end score s$1 rc=$?"
  log "start score-avg s$1"; $PY benchmarks/val_curve.py disconet@runs/curve-s$1 v2vnet@runs/curve-s$1 upper-bound@runs/curve-s$1 --epochs 12 --average 10,11,12 --out $D/seed-$1-avg > $L/score-avg-s$1.log 2>&1; log "end score-avg s$1 rc=$?"; }
qa() { for s in ${SEEDS:-8 7 9 10}; do disco $s; done; log "queue A done"; }
qb() { while ! grep -q "cache runs/curve-s8/cache" $L/disconet-s8.log 2>/dev/null; do sleep 10; done
  v2v 8; v2v 7; score 8; v2v 9; score 7; v2v 10; score 9; score 10; log "queue B done"; }
qa & qb & wait
