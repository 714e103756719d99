#!/usr/bin/env bash
# FARM against its base on a GPU machine that may be taken back at any time (issue 11): mine the
# clips the base fails at 1.25x, fine-tune a FARM variant on them in segments, evaluate both.
#
#   bash benchmarks/run_farm.sh mine                 the base plays the motions' (training) clips at 1.25x -> runs/mine
#   bash benchmarks/run_farm.sh train VARIANT [MIN]  fine-tune on the mined clips for MIN minutes of this
#                                                    segment (default: the whole 10-minute budget)
#   bash benchmarks/run_farm.sh sweep VARIANT...     train each variant in turn for BUDGET minutes, within one
#                                                    device call: a variant that would not end inside
#                                                    DEADLINE_S (default 580) s of the sweep's start is skipped
#                                                    (the device's 10-minute calls; without such a
#                                                    limit, set DEADLINE_S high)
#   bash benchmarks/run_farm.sh eval VARIANT...      evaluate the base and each variant at 1.0x, 1.25x, 1.5x
#
# BASE (default checkpoints/base_fast.pt) is the base checkpoint. EVAL_EVERY (default: the
# preset's) sets a new run's iterations between in-training evaluations, which the clock counts. MOTIONS (default: embedded and
# $ASAP_DATA, the 46 clips) names the datasets, e.g. MOTIONS=corpus.npz; SPLIT (default none), e.g.
# SPLIT=benchmarks/splits/corpus_v1.json, keeps its validation clips out of mining and training
# (evaluated beside them) and makes eval score the mined clips and the split apart. A variant's run continues from
# runs/farm_<variant> when it holds a checkpoint (same machine), else from the parts a previous
# call brought back ($CARRY/farm_<variant>_latest.pt.part*), else as a new run from the actor and
# critic one brought back ($CARRY/farm_<variant>_weights.pt and _weights_critic.pt, or their
# .part* files: the best pass's policy, its minutes counting on; BUDGET is the whole run's), else
# it starts from BASE. Out ($OUT, default
# bench_out/): mined_clips.json, farm_<variant>_latest.pt.part* (< 16 MB each, when it is at most
# PARTS_MAX_MB=45 MB in all; PARTS=0: none),
# farm_<variant>_weights.pt (the actor of the best evaluation, float16) and its critic
# farm_<variant>_weights_critic.pt, each cut into .part* files over 15 MB (join with cat), farm_logs.tgz (logs, CSVs, the
# evaluation tables). eval compares the base and every variant named in one table per clip set.
set -u
cd "$(dirname "$0")/.."
. benchmarks/parts.sh
what=${1:?usage: run_farm.sh mine | train VARIANT [MIN] | sweep VARIANT... | eval VARIANT...}
shift
out=${OUT:-bench_out}
carry=${CARRY:-.carry}
base=${BASE:-checkpoints/base_fast.pt}
read -r -a motions <<< "${MOTIONS:-embedded ${ASAP_DATA:-../shared/data/asap_smpl}}"
split=()
[ -n "${SPLIT:-}" ] && split=(--split "$SPLIT")
mkdir -p "$out" runs/logs
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
if [ "$what" != mine ] && [ ! -f runs/mine/mined_clips.json ] && [ -f "$carry/mined_clips.json" ]; then
  mkdir -p runs/mine && cp "$carry/mined_clips.json" runs/mine/  # mined on another machine
fi
log() { tr '\r' '\n' | grep -v '^\s*$' > "runs/logs/$1.log"; }

case $what in
  mine)
    python -m farm_warp.train --stage mine --base-checkpoint "$base" --motions "${motions[@]}" "${split[@]}" \
      --out runs/mine --quiet 2> >(log mine)
    cp runs/mine/mined_clips.json "$out/" ;;
  train)
    variant=${1:?usage: run_farm.sh train VARIANT [MIN]}
    segment=${2:-}
    run=runs/farm_$variant
    if join_parts "$carry/farm_${variant}_latest.pt" "$run/checkpoints/latest.pt"; then
      cp "$carry/farm_${variant}_progress.csv" "$run/progress.csv" 2>/dev/null
    fi
    pair="$carry/farm_${variant}_weights"  # an earlier call's actor and critic, joined from their parts
    for f in "$pair.pt" "${pair}_critic.pt"; do join_parts "$f" "$f"; done
    args=(--motions "${motions[@]}" --time-limit "${BUDGET:-10}")
    new=(--stage farm --clips runs/mine/mined_clips.json "${split[@]}" --variant "$variant" --out "$run")
    [ -n "${EVAL_EVERY:-}" ] && new+=(--eval-every "$EVAL_EVERY")  # a new run's; --resume keeps its own
    if [ -f "$run/checkpoints/latest.pt" ]; then args+=(--resume "$run")  # its own clips and config
    elif [ -f "$pair.pt" ] && [ -f "${pair}_critic.pt" ]; then args+=("${new[@]}" --init-from "$pair.pt")
    else args+=("${new[@]}" --base-checkpoint "$base"); fi
    [ -n "$segment" ] && args+=(--stop-after "$segment")
    python -m farm_warp.train "${args[@]}" 2> >(log "farm_$variant")
    echo "== farm $variant: exit $?"
    grep -E "eval success|error|Error" "runs/logs/farm_$variant.log" | tail -n 3
    cp "$run/progress.csv" "runs/logs/farm_${variant}_progress.csv" 2>/dev/null
    cp "$run/progress.csv" "$out/farm_${variant}_progress.csv" 2>/dev/null
    kept="$run/checkpoints/best.pt"  # the best pass's policy; without in-training passes, the last
    [ -f "$kept" ] || kept="$run/checkpoints/latest.pt"
    if [ -f "$kept" ]; then  # the actor, and its critic apart (only going on training needs it)
      python -m farm_warp.export --checkpoint "$kept" \
        --weights "$run/export/farm_${variant}_weights.pt" --critic-apart
      for f in "farm_${variant}_weights.pt" "farm_${variant}_weights_critic.pt"; do
        cp "$run/export/$f" "$out/" && cut_large "$out/$f"
      done
    fi
    send_parts "$run/checkpoints/latest.pt" "$out/farm_${variant}_latest.pt" ;;
  sweep)
    [ $# -ge 1 ] || { echo "usage: run_farm.sh sweep VARIANT..." >&2; exit 2; }
    start=$(date +%s)
    # A variant's wall time: its training minutes plus start-up, evaluations and export (~75 s
    # with compiled kernels; the first one also compiles them).
    need=$(awk -v m="${BUDGET:-10}" -v o="${OVERHEAD_S:-75}" 'BEGIN { printf "%d", 60 * m + o }')
    for variant in "$@"; do
      left=$(( ${DEADLINE_S:-580} - ($(date +%s) - start) ))
      if [ "$left" -lt "$need" ]; then echo "== skip $variant: $left s left, it needs ~$need s"; continue; fi
      t=$(date +%s)
      bash benchmarks/run_farm.sh train "$variant"
      echo "== farm $variant: $(( $(date +%s) - t )) s"
    done ;;
  eval)
    [ $# -ge 1 ] || { echo "usage: run_farm.sh eval VARIANT..." >&2; exit 2; }
    checkpoints=(--checkpoint "$base")
    for variant in "$@"; do checkpoints+=(--checkpoint "runs/farm_$variant/checkpoints/best.pt"); done
    sets=(all)  # with a split: the mined clips, then every clip with training and validation apart
    [ ${#split[@]} -gt 0 ] && sets=(mined split)
    for speed in 1.0 1.25 1.5; do
      for set in "${sets[@]}"; do
        case $set in
          all) name=eval_$speed clips=() ;;
          mined) name=eval_mined_$speed clips=(--clips runs/mine/mined_clips.json) ;;
          split) name=eval_split_$speed clips=("${split[@]}") ;;
        esac
        python -m farm_warp.evaluate "${checkpoints[@]}" --motions "${motions[@]}" "${clips[@]}" \
          --speed "$speed" --out "runs/$name" 2> >(log "$name")
        echo "== $name: exit $?"
        cat "runs/$name/compare.md" 2>/dev/null | head -n 30
      done
    done ;;
  *) echo "unknown step $what" >&2; exit 2 ;;
esac
tar -czf "$out/farm_logs.tgz" --exclude='*.pt' runs/logs runs/mine runs/eval_* 2>/dev/null
exit 0
