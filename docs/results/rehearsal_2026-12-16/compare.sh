#!/bin/bash
# The paired comparisons of docs/rehearsal.md: compare.sh RESULTS_DIR > compare.md
# (RESULTS_DIR holds the <variant>_s<seed>/results.json of run_study.sh).

D=${1:-docs/results/rehearsal_2026-12-16}
FILES=$(ls $D/*_s*/results.json)
A=""; B="[goal_frame=False,rehearsal_steps=2048,reward_shape=eq10]"; C="[rehearsal_steps=2048,reward_shape=eq10]"
DL="[goal_frame=False,rehearsal_steps=2048]"; E="[reward_shape=eq10]"; F="[goal_frame=False,rehearsal_steps=16384,reward_shape=eq10]"; G="[rehearsal_steps=16384,reward_shape=eq10]"
pair() { echo "### $1 - $2"; echo; twin compare $FILES --methods "$1" "$2"; echo; }
for m in evl bayes; do
  for v in "$C" "$B" "$E" "$F" "$G"; do pair "$m$v" "$m"; done
  pair "$m$B" "$m$DL"; pair "$m$C" "$m$E"; pair "$m$F" "$m$B"; pair "$m$G" "$m$C"; pair "$m$G" "$m$F"
done
for v in "$A" "$C" "$B" "$DL" "$E" "$F" "$G"; do pair "evl$v" "bayes$v"; done
for m in evl bayes; do pair "$m" fixed; pair "$m$C" fixed; pair "$m$F" fixed; pair "$m$G" fixed; done
