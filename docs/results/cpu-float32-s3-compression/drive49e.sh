#!/bin/bash
# Session 49: `bench compression --config cpu --seed 3` beside session 48's seed-3 Table 1
# (reuses its teacher, V2VNet, DiscoNet, DiscoNet(16), lower-bound; trains r2, r4, r8, r32).
cd /work/wt-run
L=runs/logs49
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
log "compression s3 start"
.venv/bin/python -m v2xsim bench compression --config cpu --seed 3 --out runs/all-s3-s48 > $L/bench-compression-s3.log 2>&1
log "compression s3 rc=$?"
