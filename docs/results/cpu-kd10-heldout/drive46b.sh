#!/bin/bash
# Session 46 driver 2: ap07-prereg.md, seed 7, λ_kd 1e1 against 1 (V2VNet not retrained).
cd /work/wt-run
L=runs/logs46
log() { echo "$(date -u +%T) $*" >> $L/drive.log; }
PY=.venv/bin/python
F32=(--set train.float32_steps_per_epoch=150)
mkdir -p runs/kd10-s7 runs/kd1-s7/checkpoints
cp -al runs/kd10-s8/cache runs/kd10-s7/cache
export OMP_NUM_THREADS=2
log "s7 teacher start"
$PY -m v2xsim bench upper-bound --config cpu "${F32[@]}" --set train.float32_lambda_kd=10 --seed 7 --jobs 1 --resume --out runs/kd10-s7 > $L/bench-upper-bound-s7.log 2>&1
rc=$?
log "s7 teacher rc=$rc"
[ $rc -ne 0 ] && exit 1
cp -al runs/kd10-s8/cache runs/kd1-s7/cache
cp runs/kd10-s7/checkpoints/upper-bound.pt runs/kd1-s7/checkpoints/
export OMP_NUM_THREADS=1
log "s7 disconets start"
( $PY -m v2xsim bench disconet --config cpu "${F32[@]}" --set train.float32_lambda_kd=10 --seed 7 --jobs 1 --keep-epochs --resume --out runs/kd10-s7 > $L/bench-disconet-kd10-s7.log 2>&1; echo "$(date -u +%T) s7 kd10 rc=$?" >> $L/drive.log ) &
A=$!
( $PY -m v2xsim bench disconet --config cpu "${F32[@]}" --set train.float32_lambda_kd=1 --seed 7 --jobs 1 --keep-epochs --resume --out runs/kd1-s7 > $L/bench-disconet-kd1-s7.log 2>&1; echo "$(date -u +%T) s7 kd1 rc=$?" >> $L/drive.log ) &
B=$!
wait $A
wait $B
export OMP_NUM_THREADS=2
S="@train.float32_steps_per_epoch=150@train.float32_lambda_kd"
log "s7 bootstrap start"
$PY benchmarks/bootstrap_ap.py "upper-bound@runs/kd10-s7${S}=10.0" "disconet@runs/kd10-s7${S}=10.0" "disconet@runs/kd1-s7${S}=1.0" --eval-data data/v2xsim-heldout --resample frames scenes --pairs all > $L/bootstrap-s7.log 2>&1
log "s7 bootstrap rc=$?"
log "s7 done"
