#!/bin/bash
# Session 49 driver: prereg docs/results/cpu-s3-v2vnet-zero-state/prereg.md.
cd /work/wt-run
L=runs/logs49
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
R=runs/all-s3-s48
log "train start"
$PY -m v2xsim bench v2vnet-zero-state --config cpu --seed 3 --jobs 1 --out $R > $L/bench.log 2>&1
log "train rc=$?"
$PY benchmarks/bootstrap_ap.py upper-bound@$R disconet@$R v2vnet@$R v2vnet-zero-state@$R lower-bound@$R --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap.log 2>&1
log "bootstrap rc=$?"
