#!/bin/bash
# The rehearsal design study of docs/rehearsal.md: 5 variants x seeds 0-5, 2 subjects per
# board, 5 training episodes of 800 steps, one experiment at a time with 2 workers.
# Usage: run_study.sh OUT_DIR   (then copy OUT_DIR/*/results.json here). The record here ran
# seeds 0-4 of A-C and 0-1 of D (the rest skipped for time; see docs/rehearsal.md).
set -e
OUT=${1:-/tmp/h14study}
COMMON="--boards walled open --subjects 2 --iterations 5 --workers 2"
for S in 0 1 2 3 4 5; do
  run() { name=$1; shift; [ -f $OUT/${name}_s$S/results.json ] || nice -n 5 twin experiment $COMMON --seed $S --out $OUT/${name}_s$S "$@" | tail -1; }
  run A_goal_frame --methods evl bayes fixed
  run B_rehearsal_eq10 --methods evl bayes --no-goal-frame --rehearsal-steps 2048 --reward-shape eq10
  run C_both_eq10 --methods evl bayes --rehearsal-steps 2048 --reward-shape eq10
  run D_rehearsal_log --methods evl bayes --no-goal-frame --rehearsal-steps 2048 --reward-shape log
  run E_goal_frame_eq10 --methods evl bayes --reward-shape eq10
done
