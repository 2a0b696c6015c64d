#!/bin/bash
# Session 49: seed 3's bootstrap again, after the ROW fix (ebc9454+1).
cd /work/wt-run
L=runs/logs49
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
R=runs/all-s3-s48
$PY benchmarks/bootstrap_ap.py upper-bound@$R disconet@$R v2vnet@$R v2vnet-zero-state@$R lower-bound@$R --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap.log 2>&1
log "bootstrap s3 (again) rc=$?"
