#!/bin/bash
# Session 46 driver: prereg docs/results/cpu-kd10-heldout/prereg.md, seed 8, λ_kd 1e1 against 1.
cd /work/wt-run
L=runs/logs46
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
log "generate train/val"
$PY -m v2xsim generate --town grid --scenes 100 --workers 2 --overwrite > $L/generate.log 2>&1
rc=$?
log "generate rc=$rc"
[ $rc -ne 0 ] && exit 1
export OMP_NUM_THREADS=1
F32=(--set train.float32_steps_per_epoch=150)
log "chain A disconet kd10 start"
( $PY -m v2xsim bench disconet --config cpu "${F32[@]}" --set train.float32_lambda_kd=10 --seed 8 --jobs 1 --keep-epochs --resume --out runs/kd10-s8 > $L/bench-disconet-kd10.log 2>&1; echo "$(date -u +%T) chain A rc=$?" >> $L/drive.log ) &
A=$!
while ! ls runs/kd10-s8/cache/*/index.json > /dev/null 2>&1; do sleep 10; done
log "cache ready; chain B v2vnet start"
(
  $PY -m v2xsim bench v2vnet --config cpu "${F32[@]}" --set train.float32_lambda_kd=10 --seed 8 --jobs 1 --keep-epochs --resume --out runs/kd10-s8 > $L/bench-v2vnet.log 2>&1
  echo "$(date -u +%T) v2vnet rc=$?" >> $L/drive.log
  # the teacher is whole once DiscoNet, which distils from it, has written its first checkpoint
  while [ ! -f runs/kd10-s8/checkpoints/disconet.pt ]; do sleep 10; done
  mkdir -p runs/kd1-s8/checkpoints
  cp -al runs/kd10-s8/cache runs/kd1-s8/cache
  cp runs/kd10-s8/checkpoints/upper-bound.pt runs/kd1-s8/checkpoints/
  echo "$(date -u +%T) disconet kd1 start" >> $L/drive.log
  $PY -m v2xsim bench disconet --config cpu "${F32[@]}" --set train.float32_lambda_kd=1 --seed 8 --jobs 1 --keep-epochs --resume --out runs/kd1-s8 > $L/bench-disconet-kd1.log 2>&1
  echo "$(date -u +%T) chain B rc=$?" >> $L/drive.log
) &
B=$!
log "generate held-out"
$PY -m v2xsim generate --town grid --scenes 100 --first-scene 100 --split test --workers 1 --out data/v2xsim-heldout --overwrite > $L/generate-heldout.log 2>&1
rc=$?
log "generate held-out rc=$rc"
wait $A
wait $B
log "chains done"
export OMP_NUM_THREADS=2
S="@train.float32_steps_per_epoch=150@train.float32_lambda_kd"
log "bootstrap start"
$PY benchmarks/bootstrap_ap.py "upper-bound@runs/kd10-s8${S}=10.0" "disconet@runs/kd10-s8${S}=10.0" "disconet@runs/kd1-s8${S}=1.0" "v2vnet@runs/kd10-s8${S}=10.0" --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap.log 2>&1
rc=$?
log "bootstrap rc=$rc"
log "done"
