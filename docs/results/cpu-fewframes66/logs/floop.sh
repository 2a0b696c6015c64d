#!/bin/bash
# one loop of prereg.md: per seed given, the teacher, DiscoNet and the DiscoGraph without KD at
# every 25th training key frame, 24 epochs x 80 steps (prereg.md's amendment); one thread
# each; run from a clone of the prereg's commit
# (PYTHONPATH=the clone), writing into /work/main/runs
cd /tmp/f66clone
F="batch/s\|it/s\|step/s\|frame/s\|s/batch"
for N in "$@"; do
  S="--config cpu --seed $N --jobs 1 --data /work/main/data/v2xsim --out /work/main/runs/f66-s$N --set data.train_frame_stride=25 --set train.epochs=24 --set train.milestones=(18,)"
  for M in upper-bound disconet discograph; do
    echo "=== $(date -u +%T) seed $N $M"
    PLUGIN=""; [ "$M" = discograph ] && PLUGIN="--plugin docs/results/cpu-kdgain62/discograph.py"
    PYTHONPATH=/tmp/f66clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench $M $PLUGIN $S 2>&1 \
      | tr '\r' '\n' | grep -v "$F"
  done
done
echo "=== $(date -u +%T) done"
