#!/bin/bash
# Session 45, descriptive addendum after the reading: AP by who sees the car, on the held-out set.
cd /work/wt-run
export OMP_NUM_THREADS=2
AT="@train.float32_steps_per_epoch=150@train.float32_lambda_kd=1.0@model.widths=(8,16,64,64,128)"
( time .venv/bin/python benchmarks/ap_by_visibility.py "upper-bound@runs/msg64-s8$AT" "disconet@runs/msg64-s8$AT" "v2vnet@runs/msg64-s8$AT" --eval-data data/v2xsim-heldout ) > runs/logs45/visibility-heldout-s8.log 2>&1
echo "$(date -u +%T) visibility rc=$?" >> runs/logs45/drive.log
