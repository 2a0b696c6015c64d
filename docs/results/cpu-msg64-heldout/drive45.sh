#!/bin/bash
# Session 45 driver: prereg docs/results/cpu-msg64-heldout/prereg.md, seed 8, 2x wider message.
cd /work/wt-run
L=runs/logs45
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
log "generate train/val"
$PY -m v2xsim generate --town grid --scenes 100 --workers 2 --overwrite > $L/generate.log 2>&1
rc=$?
log "generate rc=$rc"
[ $rc -ne 0 ] && exit 1
export OMP_NUM_THREADS=1
SETS=(--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1 --set "model.widths=(8,16,64,64,128)")
log "chain A disconet start"
( $PY -m v2xsim bench disconet --config cpu "${SETS[@]}" --seed 8 --jobs 1 --keep-epochs --resume --out runs/msg64-s8 > $L/bench-disconet.log 2>&1; echo "$(date -u +%T) chain A rc=$?" >> $L/drive.log ) &
A=$!
while ! ls runs/msg64-s8/cache/*/index.json > /dev/null 2>&1; do sleep 10; done
log "cache ready; chain B v2vnet start"
( $PY -m v2xsim bench v2vnet --config cpu "${SETS[@]}" --seed 8 --jobs 1 --keep-epochs --resume --out runs/msg64-s8 > $L/bench-v2vnet.log 2>&1; echo "$(date -u +%T) chain B rc=$?" >> $L/drive.log ) &
B=$!
log "generate held-out"
$PY -m v2xsim generate --town grid --scenes 100 --first-scene 100 --split test --workers 1 --out data/v2xsim-heldout --overwrite > $L/generate-heldout.log 2>&1
rc=$?
log "generate held-out rc=$rc"
wait $A
wait $B
log "chains done"
export OMP_NUM_THREADS=2
AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0@model.widths=(8,16,64,64,128)"
log "bootstrap start"
$PY benchmarks/bootstrap_ap.py "upper-bound@runs/msg64-s8$AT" "disconet@runs/msg64-s8$AT" "v2vnet@runs/msg64-s8$AT" --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap.log 2>&1
rc=$?
log "bootstrap rc=$rc"
log "done"
