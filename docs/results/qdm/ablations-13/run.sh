#!/usr/bin/env bash
# Paper 000's Table I ablations on attempt 13's recipe, resumable:   bash docs/results/qdm/ablations-13/run.sh WORK
#
# The earlier ablations (../ablations/) were measured against attempt 3's recipe at 6000 epochs, which
# never reached B or D. This trains each ablation as attempt 13 trained the model: the same recorded data
# (WORK/data/stack, recorded here if missing), the same flags and seed, 10,000 epochs with the cosine
# schedule, and one flag changed. Both runs train at once on one thread each, and each is judged in the
# model's cells: raw and averaged weights at the same snapshots, 50 trials each, in the same form
# (the steps: ../driver.sh). Horizon 1 is left out: it takes 3.4x the time per epoch (../ablations/README.md).
set -euo pipefail
WORK=$(realpath "$1")
EPOCHS=10000
SNAPSHOTS="4000 5000 8000 8500 9000 9500 10000"
declare -A FLAGS=([nosoftmax]=--no-softmax [nohier]=--no-hierarchy)
LOG=ablations.log
HERE=$(dirname "$(realpath "$0")")
mkdir -p "$WORK" && cd "$WORK"
source "$HERE/../driver.sh"

# A session ends before the runs do: the checkpoints committed beside this script (resume/NAME/) let a
# fresh machine go on from there.
for name in "${!FLAGS[@]}"; do resume_from "$HERE/resume/$name" "$name"; done
record_stack
for name in "${!FLAGS[@]}"; do
    train "$name" 1 --lr-schedule cosine "${FLAGS[$name]}" & watch_snapshots "$name" &
done
wait
evaluate "${!FLAGS[@]}"
log "all done"
