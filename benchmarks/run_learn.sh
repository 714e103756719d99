#!/usr/bin/env bash
# The learning benchmarks on a GPU machine that may be taken back at any time: every call
# trains one segment and leaves what the next call needs in $OUT (default bench_out/).
#
#   bash benchmarks/run_learn.sh walk [MIN]    DeepMimic walk alone: target 100%, 5 min budget
#   bash benchmarks/run_learn.sh asap [MIN]    ASAP video_walk_level1 alone: target 100%, 5 min budget
#   bash benchmarks/run_learn.sh all46 [MIN]   embedded + ASAP (46 clips): target 90%, 20 min budget
#
# MIN caps this segment's minutes (default: the whole budget). INIT=CKPT starts a new run from
# that checkpoint's policy (its training minutes count toward the budget). AVERAGE=DECAY
# evaluates and saves a moving average of the weights (--set weight_average_decay=DECAY).
# SET="KEY=VALUE ..." passes more config overrides (--set KEY=VALUE each), e.g.
# SET=policy.log_std=-2.5 for less exploration noise than the preset's.
# A run continues from runs/learn_<case> when it holds a checkpoint (same machine), else from
# the parts of one a previous call brought back and the next one carried in
# ($CARRY/<case>_latest.pt.part*, with $CARRY/<case>_progress.csv); else it starts fresh.
# Out: <case>.jsonl (bench_learn's line), <case>_progress.csv, <case>.log,
# <case>_latest.pt.part* (< 16 MB each, at most PARTS_MAX_MB=45 MB in all; PARTS=0: none) and <case>_best_weights.pt (float16,
# the best evaluation's policy; WEIGHTS=0: none).
set -u
cd "$(dirname "$0")/.."
. benchmarks/parts.sh
case_name=${1:?usage: run_learn.sh walk|asap|all46 [MIN]}
segment=${2:-}
out=${OUT:-bench_out}
carry=${CARRY:-.carry}
asap=${ASAP_DATA:-../shared/data/asap_smpl}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
case $case_name in
  walk) args=(--motions embedded --clips walk --target 1.0 --minutes 5) ;;
  asap) args=(--motions "$asap" --clips video_walk_level1_filter_amass --target 1.0 --minutes 5) ;;
  all46) args=(--motions embedded "$asap" --target 0.9 --minutes 20) ;;
  *) echo "unknown case $case_name" >&2; exit 2 ;;
esac
run=runs/learn_$case_name
if join_parts "$carry/${case_name}_latest.pt" "$run/checkpoints/latest.pt"; then
  cp "$carry/${case_name}_progress.csv" "$run/progress.csv" 2>/dev/null
  echo "== reassembled $run/checkpoints/latest.pt from $carry"
fi
resume=()
if [ -f "$run/checkpoints/latest.pt" ]; then
  resume=(--resume)
elif [ -n "${INIT:-}" ]; then  # a new run from a policy, e.g. INIT=checkpoints/base_fast.pt: its minutes count
  resume=(--init-from "$INIT")
fi
stop=()
[ -n "$segment" ] && stop=(--stop-after "$segment")
overrides=()
[ -n "${AVERAGE:-}" ] && overrides=(--set "weight_average_decay=$AVERAGE")
for kv in ${SET:-}; do overrides+=(--set "$kv"); done
start=$(date +%s)
python benchmarks/bench_learn.py --case "$case_name" --out "$run" "${resume[@]}" "${args[@]}" "${stop[@]}" "${overrides[@]}" \
  2> >(tr '\r' '\n' | grep -v '^\s*$' > "$out/$case_name.log") | tee -a "$out/$case_name.jsonl"
echo "== $case_name: exit ${PIPESTATUS[0]} after $(( $(date +%s) - start )) s"
cp "$run/progress.csv" "$out/${case_name}_progress.csv" 2>/dev/null
if [ "${WEIGHTS:-1}" = 1 ] && [ -f "$run/checkpoints/best.pt" ]; then
  python -m farm_warp.export --checkpoint "$run/checkpoints/best.pt" --weights "$out/${case_name}_best_weights.pt"
fi
send_parts "$run/checkpoints/latest.pt" "$out/${case_name}_latest.pt"
grep -E "eval success|done|error|Error" "$out/$case_name.log" | tail -n 4
