#!/usr/bin/env bash
# All GPU measurements, in the order the closing notes and README report them.
#   bash benchmarks/run_gpu.sh [check|sim|motion|env|train ...]   (default: all)
# Each part appends JSON lines to $OUT/<part>.jsonl (OUT defaults to bench_out/).
set -u
cd "$(dirname "$0")/.."
out=${OUT:-bench_out}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
parts=("$@")
[ ${#parts[@]} -eq 0 ] && parts=(check sim motion env train)
for part in "${parts[@]}"; do
  case $part in
    check) script=benchmarks/gpu_check.py ;;
    *) script=benchmarks/bench_$part.py ;;
  esac
  echo "== $part: python $script"
  start=$(date +%s)
  python "$script" 2>"$out/$part.err" | tee -a "$out/$part.jsonl"
  echo "== $part: exit ${PIPESTATUS[0]} after $(( $(date +%s) - start )) s"
  tail -n 5 "$out/$part.err"
done
