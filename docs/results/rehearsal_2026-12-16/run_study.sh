#!/bin/bash
# The rehearsal design study of docs/rehearsal.md: 7 variants x seeds 0-5, 2 subjects per
# board, 5 training episodes of 800 steps, one experiment at a time with 2 workers.
# Usage: run_study.sh OUT_DIR   (then copy OUT_DIR/*/results.json here; compare.sh OUT_DIR
# > compare.md). An existing OUT_DIR/<variant>_s<seed>/results.json is kept, so an
# interrupted study resumes. The record ran A-E seeds 0-4 (A-C, E) and 0-1 (D) on 2026-12-16
# from commit 088560a, the rest the same day from 3fdd45d (the same numbers: no numerical
# change between them, and --rehearsal-steps 0 reproduces the base sessions to the digit).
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
# 8x the rehearsal budget: a learner that has to climb, and one with the goal frame too.
for S in 0 1 2 3 4 5; do
  run() { name=$1; shift; [ -f $OUT/${name}_s$S/results.json ] || nice -n 5 twin experiment $COMMON --seed $S --out $OUT/${name}_s$S "$@" | tail -1; }
  run F_rehearsal16k_eq10 --methods evl bayes --no-goal-frame --rehearsal-steps 16384 --reward-shape eq10
done
for S in 0 1 2 3 4 5; do
  run() { name=$1; shift; [ -f $OUT/${name}_s$S/results.json ] || nice -n 5 twin experiment $COMMON --seed $S --out $OUT/${name}_s$S "$@" | tail -1; }
  run G_both16k_eq10 --methods evl bayes --rehearsal-steps 16384 --reward-shape eq10
done
