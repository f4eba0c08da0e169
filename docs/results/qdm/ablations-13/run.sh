#!/usr/bin/env bash
# Paper 000's Table I ablations on attempt 13's recipe, resumable:   bash docs/results/qdm/ablations-13/run.sh WORK
#
# The earlier ablations (../ablations/) were measured against attempt 3's recipe at 6000 epochs, which
# never reached B or D. This trains each ablation as attempt 13 trained the model: the same recorded data
# (WORK/data/stack, recorded here if missing), the same flags and seed, 10,000 epochs with the cosine
# schedule, and one flag changed. Both runs train at once on one thread each, and each is judged in the
# model's cells: raw and averaged weights at the same snapshots, 50 trials each, in the same form.
# Horizon 1 is left out: it takes 3.4x the time per epoch (../ablations/README.md).
set -euo pipefail
WORK=$(realpath "$1")
DPL=${DPL:-dpl}
EPOCHS=10000
SNAPSHOTS="4000 5000 8000 8500 9000 9500 10000"
declare -A FLAGS=([nosoftmax]=--no-softmax [nohier]=--no-hierarchy)
HERE=$(dirname "$(realpath "$0")")
mkdir -p "$WORK"/{logs,snap,eval,runs}
cd "$WORK"
log() { echo "$(date -u +%H:%M:%S) $*" | tee -a logs/ablations.log; }

# A session ends before the runs do: the checkpoints committed beside this script (resume/NAME/) let a
# fresh machine go on from there. ema.pt comes with each, as a snapshot taken before the next checkpoint
# write would otherwise lack it.
for name in "${!FLAGS[@]}"; do
    if [ ! -f "runs/$name/checkpoint.pt" ] && [ -f "$HERE/resume/$name/checkpoint.pt" ]; then
        mkdir -p "runs/$name" && cp "$HERE/resume/$name"/{checkpoint.pt,ema.pt,config.json,normalization.json} "runs/$name"/
    fi
done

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
            if [ "$at" -gt $((n + 250)) ]; then log "missed snapshot $name-e$n"; break; fi
            if [ "$at" -gt "$n" ]; then snapshot "$name" "$n"; fi
            sleep 15
        done
    done
}

train() {  # train NAME: attempt 13's command with the ablation's flag, to the end, then the last snapshot
    local name=$1
    [ -d "snap/$name-e$EPOCHS" ] && return
    local resume=(); [ -f "runs/$name/checkpoint.pt" ] && resume=(--resume)
    log "train $name ${resume[*]} ${FLAGS[$name]}"
    "$DPL" train qdm --data data/stack --out "runs/$name" --pose-noise 0.02 --batch-size 1 --image-weight 10 \
        --image-decoder heatmap --sigma-bins 500 --shift 0.1 --decode fit --epochs "$EPOCHS" --threads 1 \
        --ema 0.999 --checkpoint-every 250 --lr-schedule cosine "${FLAGS[$name]}" "${resume[@]}" \
        >> "logs/train-$name.log" 2>&1
    snapshot "$name" "$EPOCHS"
}

for name in "${!FLAGS[@]}"; do
    train "$name" & watch_snapshots "$name" &
done
wait

# The final snapshots first, so that a lost machine costs the least important trials.
for n in $(echo "$SNAPSHOTS" | tr ' ' '\n' | sort -rn); do
    for name in "${!FLAGS[@]}"; do
        for weights in ema last; do
            out="eval/$name-e$n-$weights"
            [ -f "$out/done" ] || [ ! -d "snap/$name-e$n" ] && continue
            log "eval $out"
            "$DPL" eval "snap/$name-e$n" --weights "$weights" --trials 10 --command-hz 70 --camera-fps 35 \
                --input-ratio 0 --hold-after-demo --workers 2 --out "$out" > "logs/eval-$name-e$n-$weights.log" 2>&1
            touch "$out/done"
        done
    done
done
log "all done"
