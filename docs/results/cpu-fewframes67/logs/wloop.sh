#!/bin/bash
# one loop of prereg.md: V2VNet for each seed given, then the lower-bound for each, then
# When2com* for each, at session 66's 320-frame schedule (every 25th training key frame, 24
# epochs x 80 steps); one thread each; run from a clone of the prereg's commit
# (PYTHONPATH=the clone), writing into /work/main/runs
cd /tmp/f67clone
F="batch/s\|it/s\|step/s\|frame/s\|s/batch"
for M in v2vnet lower-bound when2com-pose-aware; do
  for N in "$@"; do
    S="--config cpu --seed $N --jobs 1 --data /work/main/data/v2xsim --out /work/main/runs/f67-s$N --set data.train_frame_stride=25 --set train.epochs=24 --set train.milestones=(18,)"
    echo "=== $(date -u +%T) seed $N $M"
    PYTHONPATH=/tmp/f67clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench $M $S 2>&1 \
      | tr '\r' '\n' | grep -v "$F"
  done
done
echo "=== $(date -u +%T) done"
