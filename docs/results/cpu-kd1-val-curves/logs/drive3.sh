#!/bin/bash
# session 34, driver 3 (replaces driver 2's queue B): score 8 as soon as DiscoNet 8 ends, so no core
# idles at the end; score 7 and its weight averages side by side once DiscoNet 7 and V2VNet 7 end
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
SET="--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
L=runs/logs
D=/work/main/docs/results/cpu-kd1-val-curves
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitpid() { while kill -0 $1 2>/dev/null; do sleep 10; done; }
waitfile() { while [ ! -e $1 ]; do sleep 10; done; }
bench() { log "start $1 s$2"; $PY -m v2xsim bench $1 --config cpu $SET --seed $2 --jobs 1 --keep-epochs --out runs/curve-s$2 > $L/$1-s$2.log 2>&1; log "end $1 s$2 rc=$?"; }
curve() { log "start score s$1"; $PY benchmarks/val_curve.py disconet@runs/curve-s$1 v2vnet@runs/curve-s$1 upper-bound@runs/curve-s$1 --out $D/seed-$1 > $L/score-s$1.log 2>&1; log "end score s$1 rc=$?"; }
avg() { log "start score-avg s$1"; $PY benchmarks/val_curve.py disconet@runs/curve-s$1 v2vnet@runs/curve-s$1 upper-bound@runs/curve-s$1 --epochs 12 --average 10,11,12 --out $D/seed-$1-avg > $L/score-avg-s$1.log 2>&1; log "end score-avg s$1 rc=$?"; }
qb() { waitpid $1; log "end upper-bound s7 (driver 2's run)"; touch $L/done-upper-bound-s7; bench v2vnet 7; touch $L/done-v2vnet-s7; }
qs8() { waitfile $L/done-disconet-s8; curve 8; avg 8; }
qs7() { waitfile $L/done-disconet-s7; waitfile $L/done-v2vnet-s7; curve 7 & sleep 5; avg 7; wait; log "scores done"; }
log "driver 3 takes over driver 2's queue B"
qb 3849 & qs8 & qs7 & wait
