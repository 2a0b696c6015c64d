#!/bin/bash
# one loop of prereg.md: per seed given, the teacher, then (once prereg.md's T is committed in
# T.txt) DiscoNet at that KD temperature; one thread each; run from a clone of commit e6ab375
# (PYTHONPATH=the clone), writing into /work/main/runs
cd /tmp/t65clone
F="batch/s\|it/s\|step/s\|frame/s"
for N in "$@"; do
  OUT=/work/main/runs/t65-s$N
  echo "=== $(date -u +%T) seed $N upper-bound"
  PYTHONPATH=/tmp/t65clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench upper-bound --config cpu \
    --seed $N --jobs 1 --data /work/main/data/v2xsim --out $OUT 2>&1 | tr '\r' '\n' | grep -v "$F"
  while ! git -C /work/main cat-file -e HEAD:docs/results/cpu-temp65/T.txt 2>/dev/null; do sleep 20; done
  T=$(git -C /work/main show HEAD:docs/results/cpu-temp65/T.txt)
  echo "=== $(date -u +%T) seed $N disconet, train.kd_temperature=$T"
  PYTHONPATH=/tmp/t65clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench disconet --config cpu \
    --seed $N --jobs 1 --data /work/main/data/v2xsim --out $OUT --set train.kd_temperature=$T \
    2>&1 | tr '\r' '\n' | grep -v "$F"
done
echo "=== $(date -u +%T) done"
