#!/usr/bin/env bash
# Attempt 13 end to end, resumable:   bash docs/results/qdm/attempt-13/run.sh WORK
#
# Attempt 12's recipe and driver with one run: the cosine schedule over the paper's 10,000 epochs, on both
# cores. Records the data once (or uses WORK/data/stack if it is there), trains (resuming what a lost
# machine left), keeps the snapshots fixed in advance and evaluates each, raw and averaged, in 50 trials
# (4000 and 5000 to see the way there; 8000-10000, the ten snapshots attempt 11 was judged by, are the result).
# Every step skips what it finds done; a snapshot whose epoch has passed is logged as missed, not taken
# from a later epoch.
set -euo pipefail
WORK=$(realpath "$1")
DPL=${DPL:-dpl}
EPOCHS=10000
SNAPSHOTS="4000 5000 8000 8500 9000 9500 10000"
NAME=cosine
HERE=$(dirname "$(realpath "$0")")
mkdir -p "$WORK"/{logs,snap,eval,runs}
cd "$WORK"
# A session ends before the run does and its machine may go with it: the checkpoint committed beside this
# script (resume/) lets a fresh machine go on from there instead of from epoch 0. ema.pt comes with it, as
# the trainer writes it only at the next checkpoint and a snapshot taken before that would lack it.
if [ ! -f "runs/$NAME/checkpoint.pt" ] && [ -f "$HERE/resume/checkpoint.pt" ]; then
    mkdir -p "runs/$NAME" && cp "$HERE"/resume/{checkpoint.pt,ema.pt,config.json,normalization.json} "runs/$NAME"/
fi
log() { echo "$(date -u +%H:%M:%S) $*" | tee -a logs/run.log; }

[ -f data/stack/dataset.json ] || "$DPL" record --task stack --device script --headless --episodes 3 \
    --positions A,C,E --out data/stack > logs/record.log 2>&1

last_epoch() { tail -n 1 "runs/$1/metrics.csv" 2>/dev/null | cut -d, -f1 | grep -E '^[0-9]+$' || echo 0; }

snapshot() {  # copy RUN's checkpoint and average as they stand into snap/RUN-eN
    local name=$1 n=$2 dest="snap/$1-e$2"
    [ -d "$dest" ] && return
    mkdir -p "$dest.tmp" && cp "runs/$name"/*.pt "runs/$name"/*.json "$dest.tmp"/ && mv "$dest.tmp" "$dest"
    log "snapshot $dest"
}

watch_snapshots() {  # checkpoint n is complete once epoch n+1 has begun: the trainer saves before it goes on
    local name=$1 n
    for n in $SNAPSHOTS; do
        [ "$n" -lt "$EPOCHS" ] || continue
        while [ ! -d "snap/$name-e$n" ]; do
            local at; at=$(last_epoch "$name")
            if [ "$at" -gt "$n" ] && [ "$at" -gt $((n + 250)) ]; then log "missed snapshot $name-e$n"; break; fi
            if [ "$at" -gt "$n" ]; then snapshot "$name" "$n"; fi
            sleep 15
        done
    done
}

train() {  # train NAME [FLAGS]: to the end, then the last snapshot
    local name=$1; shift
    [ -d "snap/$name-e$EPOCHS" ] && return
    local resume=(); [ -f "runs/$name/checkpoint.pt" ] && resume=(--resume)
    log "train $name ${resume[*]} $*"
    "$DPL" train qdm --data data/stack --out "runs/$name" --pose-noise 0.02 --batch-size 1 --image-weight 10 \
        --image-decoder heatmap --sigma-bins 500 --shift 0.1 --decode fit --epochs "$EPOCHS" --threads 2 \
        --ema 0.999 --checkpoint-every 250 "${resume[@]}" "$@" >> "logs/train-$name.log" 2>&1
    snapshot "$name" "$EPOCHS"
}

train "$NAME" --lr-schedule cosine & watch_snapshots "$NAME" &
wait

# The final snapshot first, so that a lost machine costs the least important trials.
for n in $(echo "$SNAPSHOTS" | tr ' ' '\n' | sort -rn); do
    for weights in ema last; do
        out="eval/$NAME-e$n-$weights"
        [ -f "$out/done" ] || [ ! -d "snap/$NAME-e$n" ] && continue
        log "eval $out"
        "$DPL" eval "snap/$NAME-e$n" --weights "$weights" --trials 10 --command-hz 70 --camera-fps 35 \
            --input-ratio 0 --hold-after-demo --workers 2 --out "$out" > "logs/eval-$NAME-e$n-$weights.log" 2>&1
        touch "$out/done"
    done
done
log "all done"
