#!/bin/bash
# one loop of prereg.md (session 68: session 67's script, its clone moved and tqdm's s/step lines
# filtered too): per seed given, DiscoNet (its teacher first), V2VNet, When2com* and the
# lower-bound at `cpu` as it is; one thread each; run from a clone of the prereg's commit
# (PYTHONPATH=the clone), writing into /work/main/runs
cd /tmp/f68clone
F="batch/s\|it/s\|step/s\|frame/s\|s/batch\|s/step"
for N in "$@"; do
  for M in disconet v2vnet when2com-pose-aware lower-bound; do
    echo "=== $(date -u +%T) seed $N $M"
    PYTHONPATH=/tmp/f68clone OMP_NUM_THREADS=1 .venv/bin/v2xsim bench $M --config cpu --seed $N \
      --jobs 1 --data /work/main/data/v2xsim --out /work/main/runs/f32-s$N 2>&1 \
      | tr '\r' '\n' | grep -v "$F"
  done
done
echo "=== $(date -u +%T) done"
