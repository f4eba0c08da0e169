#!/usr/bin/env bash
# Attempt 13 end to end, resumable:   bash docs/results/qdm/attempt-13/run.sh WORK
#
# Attempt 12's recipe and driver (../driver.sh) with one run: the cosine schedule over the paper's 10,000
# epochs, on both cores. Records the data once (or uses WORK/data/stack if it is there), trains (resuming
# what a lost machine left), keeps the snapshots fixed in advance and evaluates each, raw and averaged, in
# 50 trials (4000 and 5000 to see the way there; 8000-10000, the ten snapshots attempt 11 was judged by, are
# the result).
set -euo pipefail
WORK=$(realpath "$1")
EPOCHS=10000
SNAPSHOTS="4000 5000 8000 8500 9000 9500 10000"
NAME=cosine
LOG=run.log
HERE=$(dirname "$(realpath "$0")")
mkdir -p "$WORK" && cd "$WORK"
source "$HERE/../driver.sh"

# A session ends before the run does and its machine may go with it: the checkpoint committed beside this
# script (resume/) lets a fresh machine go on from there instead of from epoch 0.
resume_from "$HERE/resume" "$NAME"
record_stack
train "$NAME" 2 --lr-schedule cosine & watch_snapshots "$NAME" &
wait
evaluate "$NAME"
log "all done"
