#!/bin/bash
# session 34, driver 2: seeds 8 and 7 only (float32 here is ~2.5x slower than session 33's Zen 5),
# rebalanced: queue B trains seed 7's teacher so queue A's DiscoNet 7 starts as soon as DiscoNet 8 ends
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
L=runs/logs
D=/work/main/docs/results/cpu-kd1-val-curves
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitpid() { while kill -0 $1 2>/dev/null; do sleep 10; done; }
waitfile() { while [ ! -e $1 ]; do sleep 10; done; }
prep7() { mkdir -p runs/curve-s7; ln -sfn /work/main/runs/curve-s8/cache runs/curve-s7/cache; ln -sfn /work/main/runs/curve-s8/val-cache runs/curve-s7/val-cache; }
bench() { log "start $1 s$2"; $PY -m v2xsim bench $1 --config cpu $SET --seed $2 --jobs 1 --keep-epochs --out runs/curve-s$2 > $L/$1-s$2.log 2>&1; log "end $1 s$2 rc=$?"; }
score() { log "start score s$1"; $PY benchmarks/val_curve.py disconet@runs/curve-s$1 v2vnet@runs/curve-s$1 upper-bound@runs/curve-s$1 --out $D/seed-$1 > $L/score-s$1.log 2>&1; log "end score s$1 rc=$?"
  log "start score-avg s$1"; $PY benchmarks/val_curve.py disconet@runs/curve-s$1 v2vnet@runs/curve-s$1 upper-bound@runs/curve-s$1 --epochs 12 --average 10,11,12 --out $D/seed-$1-avg > $L/score-avg-s$1.log 2>&1; log "end score-avg s$1 rc=$?"; }
qa() { waitpid $1; log "end disconet s8 (driver 1's run)"; touch $L/done-disconet-s8; waitfile $L/done-upper-bound-s7; bench disconet 7; touch $L/done-disconet-s7; log "queue A done"; }
qb() { waitpid $1; log "end v2vnet s8 (driver 1's run)"; prep7; bench upper-bound 7; touch $L/done-upper-bound-s7; bench v2vnet 7; waitfile $L/done-disconet-s8; score 8; waitfile $L/done-disconet-s7; score 7; log "queue B done"; }
log "driver 2 takes over (seeds 8 and 7 only)"
qa 2862 & qb 2918 & wait
