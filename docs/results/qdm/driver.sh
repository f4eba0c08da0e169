# The pieces attempts 12 and 13 and the ablations on attempt 13's recipe drive their runs with; sourced by each
# run.sh after it has set EPOCHS, SNAPSHOTS and LOG and gone into WORK. Every step skips what it finds done, so
# after a lost machine the same command goes on where it stopped (a run resumes from its last checkpoint, a
# snapshot whose epoch has passed is logged as missed, not taken from a later epoch).
DPL=${DPL:-dpl}
mkdir -p logs snap eval runs
log() { echo "$(date -u +%H:%M:%S) $*" | tee -a "logs/$LOG"; }

record_stack() {  # the scripted expert once at A, C and E (deterministic: the same data on every machine)
    [ -f data/stack/dataset.json ] || "$DPL" record --task stack --device script --headless --episodes 3 \
        --positions A,C,E --out data/stack > logs/record.log 2>&1
}

resume_from() {  # resume_from DIR NAME: a checkpoint committed in DIR starts runs/NAME on a fresh machine
    # ema.pt comes with it, as the trainer writes it only at the next checkpoint and a snapshot taken before
    # that would lack it.
    local dir=$1 name=$2
    if [ ! -f "runs/$name/checkpoint.pt" ] && [ -f "$dir/checkpoint.pt" ]; then
        mkdir -p "runs/$name" && cp "$dir"/{checkpoint.pt,ema.pt,config.json,normalization.json} "runs/$name"/
    fi
}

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

train() {  # train NAME THREADS [FLAGS]: attempt 11's recipe with FLAGS, to EPOCHS, then the last snapshot
    local name=$1 threads=$2; shift 2
    [ -d "snap/$name-e$EPOCHS" ] && return
    local resume=(); [ -f "runs/$name/checkpoint.pt" ] && resume=(--resume)
    log "train $name ${resume[*]} $*"
    "$DPL" train qdm --data data/stack --out "runs/$name" --pose-noise 0.02 --batch-size 1 --image-weight 10 \
        --image-decoder heatmap --sigma-bins 500 --shift 0.1 --decode fit --epochs "$EPOCHS" --threads "$threads" \
        --ema 0.999 --checkpoint-every 250 "${resume[@]}" "$@" >> "logs/train-$name.log" 2>&1
    snapshot "$name" "$EPOCHS"
}

evaluate_cell() {  # evaluate_cell NAME EPOCH WEIGHTS: 50 trials at 70 Hz fed its own pose, unless done
    # WORKERS (default 2) changes the wall time only: every trial runs alone on one thread, from its own seed.
    local name=$1 n=$2 weights=$3 out="eval/$1-e$2-$3"
    [ -f "$out/done" ] || [ ! -d "snap/$name-e$n" ] && return
    log "eval $out"
    "$DPL" eval "snap/$name-e$n" --weights "$weights" --trials 10 --command-hz 70 --camera-fps 35 \
        --input-ratio 0 --hold-after-demo --workers "${WORKERS:-2}" --out "$out" > "logs/eval-$name-e$n-$weights.log" 2>&1
    touch "$out/done"
}

evaluate() {  # evaluate NAME...: every snapshot taken, raw and averaged
    # The final snapshots first, so that a lost machine costs the least important trials.
    local n name weights
    for n in $(echo "$SNAPSHOTS" | tr ' ' '\n' | sort -rn); do
        for name in "$@"; do
            for weights in ema last; do evaluate_cell "$name" "$n" "$weights"; done
        done
    done
}
