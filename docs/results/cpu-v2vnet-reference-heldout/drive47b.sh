#!/bin/bash
# Session 47 addendum driver: seed 9's V2VNet, own and zero state (prereg.md, addendum).
cd /work/wt-run
L=runs/logs47
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
F32=(--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1)
for d in v2vref-s9 v2vown-s9; do
  mkdir -p runs/$d
  [ -e runs/$d/cache ] || cp -al runs/kd1-s8/cache runs/$d/cache
done
train() {  # name, then bench arguments
  local name=$1; shift
  log "$name start"
  $PY -m v2xsim bench v2vnet --config cpu "${F32[@]}" "$@" --jobs 1 --keep-epochs --resume > $L/bench-$name.log 2>&1
  log "$name rc=$?"
}
train ref-s9 --set model.v2v_hidden=zeros --seed 9 --out runs/v2vref-s9 &
train own-s9 --seed 9 --out runs/v2vown-s9 &
wait
S="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
export OMP_NUM_THREADS=2
log "bootstrap s9 start"
$PY benchmarks/bootstrap_ap.py "v2vnet@runs/v2vown-s9${S}" "v2vnet@runs/v2vref-s9${S}@model.v2v_hidden=zeros" --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap-s9.log 2>&1
log "bootstrap s9 rc=$?"
