#!/bin/bash
# session 35 scorer (the prereg's amended command): each arm's val curve once its training ends
cd /work/wt-run
export OMP_NUM_THREADS=1
PY=/work/main/.venv/bin/python
L=runs/logs35
D=/work/main/docs/results/cpu-kd1-kdcar-val
log() { echo "$(date -u +%H:%M:%S) $*" >> $L/drive.log; }
for arm in "20 8" "20 7" "5 8" "5 7"; do set -- $arm; W=$1; S=$2
  while ! grep -q "end disconet w$W s$S" $L/drive.log; do sleep 20; done
  log "start score35 w$W s$S"
  nice -n 10 $PY benchmarks/val_curve.py disconet@runs/kdcar$W-s$S@train.kd_car_weight=$W --out $D/w-$W-seed-$S > $L/score35-w$W-s$S.log 2>&1
  log "end score35 w$W s$S rc=$?"
done
