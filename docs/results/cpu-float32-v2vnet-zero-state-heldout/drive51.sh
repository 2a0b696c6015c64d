#!/bin/bash
# Session 51 driver for seeds 6-8 (prereg addendum 3): one process per core, one thread each.
# lane A: teacher -> DiscoNet of seeds 6, 7, 8, then seed 8's bootstrap;
# lane B: V2VNet of seeds 6, 7, 8, then the bootstraps of seeds 6 and 7 once lane A has them.
# Each run folder starts with a copy of runs/s5-s50/cache (the same dataset and grid: same keys).
cd /work/wt-run
L=runs/logs51
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
bench() {  # method seed
  log "s$2 $1 start"
  $PY -m v2xsim bench $1 --config cpu --seed $2 --jobs 1 --out runs/s$2-s51 > $L/bench-s$2-$1.log 2>&1
  log "s$2 $1 rc=$?"
}
score() {  # seed
  R=runs/s$1-s51
  until grep -q "s$1 disconet rc=" $L/drive.log; do sleep 30; done
  log "s$1 bootstrap start"
  $PY benchmarks/bootstrap_ap.py upper-bound@$R disconet@$R v2vnet@$R \
    --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap-s$1.txt 2> $L/bootstrap-s$1.err
  log "s$1 bootstrap rc=$?"
}
case "$1" in
  A) for s in 6 7 8; do bench disconet $s; done; score 8 ;;
  B) for s in 6 7 8; do bench v2vnet $s; done; score 6; score 7 ;;
esac
