#!/bin/bash
# Session 46, descriptive (not part of the reading): AP by who sees the car on the held-out set,
# run on the core left idle while DiscoNet at λ_kd 1 trained.
cd /work/wt-run
export OMP_NUM_THREADS=1
S="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=10.0"
( time .venv/bin/python benchmarks/ap_by_visibility.py "upper-bound@runs/kd10-s8$S" "disconet@runs/kd10-s8$S" "v2vnet@runs/kd10-s8$S" --eval-data data/v2xsim-heldout ) > runs/logs46/visibility-heldout-s8.log 2>&1
echo "$(date -u +%T) visibility rc=$?" >> runs/logs46/drive.log
