#!/bin/bash
# session 36 driver, part 2: lambda_kd 0.3 / 0.1 on val (docs/results/cpu-kd-low-val/prereg.md)
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
L=runs/logs36
R=/work/main/docs/results/cpu-kd-low-val
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
waitfor() { while ! grep -q "$1" $L/drive.log; do sleep 20; done; }
arm() { local K=$1 S=$2 D=kd$1-s$2
  mkdir -p /work/main/runs/$D/checkpoints
  ln -sfn /work/main/runs/curve-s8/cache /work/main/runs/$D/cache
  ln -sfn /work/main/runs/curve-s8/val-cache /work/main/runs/$D/val-cache
  ln -sfn /work/main/runs/$D runs/$D
  cp /work/main/runs/curve-s$S/checkpoints/upper-bound.pt /work/main/runs/$D/checkpoints/
  log "start disconet kd$K s$S"
  $PY -m v2xsim bench disconet --config cpu --set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=$K --seed $S --jobs 1 --keep-epochs --out runs/$D > $L/disconet-kd$K-s$S.log 2>&1
  log "end disconet kd$K s$S rc=$?"
  $PY benchmarks/val_curve.py disconet@runs/$D@train.lambda_kd=$K --out $R/kd-$K-seed-$S > $L/score-kd$K-s$S.log 2>&1
  log "end score kd$K s$S rc=$?"; }
qa() { waitfor "end score avg s9"; arm 0.3 8; arm 0.1 8; }
qb() { waitfor "end score avg s10"; arm 0.3 7; arm 0.1 7; }
qa & qb & wait
log "drive36b done"
