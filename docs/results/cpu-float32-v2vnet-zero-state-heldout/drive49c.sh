#!/bin/bash
# Session 49: after seed 3 (drive49.sh) is scored, seed 4's V2VNet on that core; then seed 4's
# bootstrap once drive49b.sh is done too.
cd /work/wt-run
L=runs/logs49
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
R=runs/s4-s49
while ! grep -q "bootstrap rc=" $L/drive.log; do sleep 20; done
log "s4 v2vnet start"
$PY -m v2xsim bench v2vnet --config cpu --seed 4 --jobs 1 --out $R > $L/bench-s4-v2vnet.log 2>&1
log "s4 v2vnet rc=$?"
while ! grep -q "s4 v2vnet-zero-state rc=" $L/drive.log; do sleep 20; done
$PY benchmarks/bootstrap_ap.py upper-bound@$R disconet@$R v2vnet@$R v2vnet-zero-state@$R --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap-s4.log 2>&1
log "s4 bootstrap rc=$?"
