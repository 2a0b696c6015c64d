#!/bin/bash
# session 38, second driver: once V2VNet is done, DiscoNet goes on alone with both cores.
# At the next epoch boundary (its resume checkpoint rewritten) drive38.sh's process group is
# stopped and DiscoNet resumes (--resume) with 2 threads; then the val curves are scored.
cd /work/wt-run
PY=/work/main/.venv/bin/python
SET="--set model.widths=(16,32,64,128,256) --set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1"
AT="@model.widths=(16,32,64,128,256)"
L=runs/logs38
R=/work/main/docs/results/cpu-wide16-val
CK=runs/wide16-s8/checkpoints/disconet.pt
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
while ! grep -q "end v2vnet s8" $L/drive.log; do sleep 10; done
m0=$(stat -c %Y $CK)
while [ "$(stat -c %Y $CK)" = "$m0" ]; do sleep 2; done
kill -- -"$1"
log "stopped drive38 (pgid $1) at a DiscoNet epoch boundary; resuming DiscoNet with 2 threads"
export OMP_NUM_THREADS=2
$PY -m v2xsim bench disconet --config cpu $SET --seed 8 --jobs 1 --keep-epochs --resume --out runs/wide16-s8 >> $L/disconet-s8.log 2>&1
log "end disconet s8 rc=$?"
log "start score curve s8"
$PY benchmarks/val_curve.py "disconet@runs/wide16-s8$AT" "v2vnet@runs/wide16-s8$AT" "upper-bound@runs/wide16-s8$AT" \
    --epochs 10,11,12 --out $R/seed-8 > $L/score-curve-s8.log 2>&1
log "end score curve s8 rc=$?"
log "drive38b done"
