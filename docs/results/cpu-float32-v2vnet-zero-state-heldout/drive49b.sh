#!/bin/bash
# Session 49 driver for seed 4 (prereg addendum): teacher -> DiscoNet -> V2VNet(zero state) on
# one core, beside drive49.sh (seed 3) and then V2VNet on the other.
cd /work/wt-run
L=runs/logs49
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
R=runs/s4-s49
mkdir -p $R
[ -e $R/cache ] || cp -al runs/all-s3-s48/cache $R/cache
bench() {  # method
  log "s4 $1 start"
  $PY -m v2xsim bench $1 --config cpu --seed 4 --jobs 1 --out $R > $L/bench-s4-$1.log 2>&1
  log "s4 $1 rc=$?"
}
bench disconet
bench v2vnet-zero-state
