#!/usr/bin/env bash
# 2x-schedule test of "KD pays off with longer training" (session 7).
set -u
# run from the repository root (session 7 ran it from a git worktree at e985f6a, data/ linked in)
B=.venv/bin/v2xsim
S="--config cpu --data data/v2xsim --set train.steps_per_epoch=300"
stamp() { echo "=== $(date +%T) $*"; }
stamp upper+disconet; /usr/bin/time -f "real %e s" $B bench disconet $S --out runs/x2
mkdir -p runs/x2-nokd && cp -r runs/x2/cache* runs/x2-nokd/ 2>/dev/null
stamp nokd; /usr/bin/time -f "real %e s" $B bench disconet $S --set "train.kd_layers=()" --out runs/x2-nokd
stamp v2vnet; /usr/bin/time -f "real %e s" $B bench v2vnet $S --out runs/x2
stamp when2com; /usr/bin/time -f "real %e s" $B bench when2com-pose-aware $S --out runs/x2
stamp lower; /usr/bin/time -f "real %e s" $B bench lower-bound $S --out runs/x2
stamp done
