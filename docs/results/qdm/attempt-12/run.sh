#!/usr/bin/env bash
# Attempt 12 end to end, resumable:   bash docs/results/qdm/attempt-12/run.sh WORK
#
# Records the data once, trains the two runs side by side (resuming what a lost machine left), keeps the
# snapshots fixed in advance (1750 and 2000 epochs) and evaluates each, raw and averaged, in 50 trials
# (the steps: ../driver.sh).
set -euo pipefail
WORK=$(realpath "$1")
EPOCHS=2000
SNAPSHOTS="1750 2000"
LOG=run.log
HERE=$(dirname "$(realpath "$0")")
mkdir -p "$WORK" && cd "$WORK"
source "$HERE/../driver.sh"

record_stack
train constant 1 & watch_snapshots constant &
train cosine 1 --lr-schedule cosine & watch_snapshots cosine &
wait
evaluate cosine constant
log "all done"
