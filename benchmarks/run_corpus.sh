#!/usr/bin/env bash
# The corpus base on a GPU machine lent in leases: each call trains one segment of the `wide`
# base on corpus_v1's training clips (its validation clips evaluated beside them as val/*) and
# leaves in $OUT (default bench_out/) what the next lease needs.
#
#   bash benchmarks/run_corpus.sh [MIN [TRAIN_ARG...]]   one segment of at most MIN minutes (default 8);
#                                       further arguments go to farm_warp.train
#
# Where it starts from, in this order:
#   $RUN/checkpoints/latest.pt          (RUN default runs/corpus) the same warm machine: --resume, exact (optimiser, RNGs, envs)
#   $INIT (default checkpoints/base_corpus.pt, if present)
#                                       a new lease: --init-from, the policy and normalisers
#                                       only; the optimiser and the episodes restart, the
#                                       iteration, env-step and minute counts go on
#   nothing                             a new run: --preset wide --bf16
# The run stops at 60 training minutes in all (--time-limit, counted across segments).
# SPLIT names the split (default benchmarks/splits/corpus_v1.json; SPLIT= for none).
# CORPUS names the motion library (default corpus.npz, built by
#   python -m farm_warp.data import embedded ../shared/data/asap_smpl ../shared/data/cmu_bvh \
#       ../shared/data/bandai1_bvh --out corpus.npz --compact).
# Evaluation: every EVAL_EVERY (default 20) iterations a fixed sample of SAMPLE (default 32)
# training clips; every FULL_EVERY-th pass (default 5) and the segment's last, every training
# and validation clip.
# Out: base_corpus.pt and base_corpus_critic.pt (the segment's last policy, float16: the actor
# and normalisers, and the critic apart; a file over 15 MB cut into FILE.part*, rejoined by
# cat FILE.part* > FILE), corpus_progress.csv (the run's rows), corpus.log. The pair learns from the
# corpus's Bandai Namco clips (CC BY-NC 4.0): the actor is committed only at milestones, with its
# licence beside it (checkpoints/base_corpus.pt.LICENSE.md); the critic stays out of git.
set -u
cd "$(dirname "$0")/.."
. benchmarks/parts.sh
minutes=${1:-8}
out=${OUT:-bench_out}
corpus=${CORPUS:-corpus.npz}
split_file=${SPLIT-benchmarks/splits/corpus_v1.json}
init=${INIT:-checkpoints/base_corpus.pt}
run=${RUN:-runs/corpus}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
if [ ! -f "$corpus" ]; then
  echo "run_corpus.sh: CORPUS=$corpus: no such motion library (build it with farm_warp.data import, see the header)" >&2
  exit 2
fi
split=()
[ -n "$split_file" ] && split=(--split "$split_file")
evaluation=(--eval-every "${EVAL_EVERY:-20}" --set "evaluation.sample_clips=${SAMPLE:-32}"
  --set "evaluation.full_every=${FULL_EVERY:-5}")
if [ -f "$run/checkpoints/latest.pt" ]; then
  how="resume $run"
  args=(--resume "$run" --motions "$corpus")
elif [ -f "$init" ]; then
  how="init-from $init"
  # a base saved before the wide preset compiled its update (2026-12-24) still holds compile=false
  args=(--init-from "$init" --motions "$corpus" "${split[@]}" --out "$run" --time-limit 60 "${evaluation[@]}"
    --set ppo.compile=true)
else
  how="new run"
  args=(--preset wide --bf16 --motions "$corpus" "${split[@]}" --out "$run" --time-limit 60 "${evaluation[@]}")
fi
echo "== corpus segment: $how, at most $minutes min"
start=$(date +%s)
python -m farm_warp.train "${args[@]}" "${@:2}" --stop-after "$minutes" --quiet 2>&1 | tee -a "$out/corpus.log"
code=${PIPESTATUS[0]}
echo "== corpus segment: exit $code after $(($(date +%s) - start)) s"
cp "$run/progress.csv" "$out/corpus_progress.csv" 2>/dev/null
if [ -f "$run/checkpoints/latest.pt" ]; then
  python -m farm_warp.export --checkpoint "$run/checkpoints/latest.pt" --weights "$out/base_corpus.pt" --critic-apart
  cut_large "$out/base_corpus.pt" "$out/base_corpus_critic.pt"
fi
exit "$code"
