#!/bin/bash
# Session 50 driver for seed 5 (prereg addendum 2): one process per core, one thread each.
# core A: teacher -> DiscoNet; core B: V2VNet -> V2VNet (zero state); then the bootstrap.
cd /work/wt-run
L=runs/logs50
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
R=runs/s5-s50
bench() {  # method
  log "s5 $1 start"
  $PY -m v2xsim bench $1 --config cpu --seed 5 --jobs 1 --out $R > $L/bench-s5-$1.log 2>&1
  log "s5 $1 rc=$?"
}
case "$1" in
  A) bench disconet ;;
  B) sleep 60; bench v2vnet; bench v2vnet-zero-state ;;
  score)
    export OMP_NUM_THREADS=2
    log "s5 bootstrap start"
    $PY benchmarks/bootstrap_ap.py upper-bound@$R disconet@$R v2vnet@$R v2vnet-zero-state@$R \
      --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap-s5.txt 2> $L/bootstrap-s5.err
    log "s5 bootstrap rc=$?" ;;
esac
