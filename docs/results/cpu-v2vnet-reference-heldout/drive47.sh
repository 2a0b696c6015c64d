#!/bin/bash
# Session 47 driver: prereg docs/results/cpu-v2vnet-reference-heldout/prereg.md.
cd /work/wt-run
L=runs/logs47
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
export OMP_NUM_THREADS=1
F32=(--set train.float32_steps_per_epoch=150 --set train.float32_lambda_kd=1)
for s in 7 8; do
  mkdir -p runs/v2vref-s$s
  [ -e runs/v2vref-s$s/cache ] || cp -al runs/kd1-s8/cache runs/v2vref-s$s/cache
done
[ -e runs/kd1-s7/cache ] || cp -al runs/kd1-s8/cache runs/kd1-s7/cache
train() {  # name, then bench arguments
  local name=$1; shift
  log "$name start"
  $PY -m v2xsim bench v2vnet --config cpu "${F32[@]}" "$@" --jobs 1 --keep-epochs --resume > $L/bench-$name.log 2>&1
  log "$name rc=$?"
}
train ref-s8 --set model.v2v_hidden=zeros --seed 8 --out runs/v2vref-s8 &
train ref-s7 --set model.v2v_hidden=zeros --seed 7 --out runs/v2vref-s7 &
train own-s7 --seed 7 --out runs/kd1-s7 &
wait
log "trainings done"
S="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0"
Z="${S}@model.v2v_hidden=zeros"
boot() {  # seed, teacher/DiscoNet run, V2VNet(own) run
  log "bootstrap s$1 start"
  $PY benchmarks/bootstrap_ap.py "upper-bound@$2${S}" "disconet@$2${S}" "v2vnet@$3${S}" "v2vnet@runs/v2vref-s$1${Z}" --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap-s$1.log 2>&1
  log "bootstrap s$1 rc=$?"
}
boot 8 runs/kd1-s8 runs/kd10-s8 &
boot 7 runs/kd1-s7 runs/kd1-s7 &
wait
log "done"
