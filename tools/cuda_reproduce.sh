#!/usr/bin/env bash
# `agcp rl reproduce` on a many-core machine (the GPU machine's 16 cores; the learners run on its CPUs, one
# thread each), stopped LIMIT_S seconds after the start; run it again with the same OUT on the same machine
# and it goes on (finished runs and evaluations are kept, unfinished runs resume from their checkpoint).
# The small results (each run's `metrics.jsonl` and `config.json`, the evaluations, the report and its
# figures; not the checkpoints, 9 MB a run) are packed into PACK_DIR/runs.tgz, also every 30 s.
#
#   bash tools/cuda_reproduce.sh LIMIT_S PACK_DIR OUT [more `agcp rl reproduce` options]
#   environment: WORKERS=15
set -u
export PYTHONUNBUFFERED=1
T0=$(date +%s)
LIMIT=${1:?usage: bash tools/cuda_reproduce.sh LIMIT_S PACK_DIR OUT [options]}
PACK=${2:?usage: bash tools/cuda_reproduce.sh LIMIT_S PACK_DIR OUT [options]}
OUT=${3:?usage: bash tools/cuda_reproduce.sh LIMIT_S PACK_DIR OUT [options]}
shift 3
mkdir -p "$PACK" "$OUT"
pack() {  # to a temporary name, then renamed: a stop in the middle leaves the last whole tarball
  (cd "$OUT" && find runs evals RESULTS.md results \( -name '*.json' -o -name '*.jsonl' -o -name '*.md' \
    -o -name '*.png' \) 2>/dev/null \
    | tar czf "$PACK/runs.tgz.tmp" -T - 2>/dev/null) && mv "$PACK/runs.tgz.tmp" "$PACK/runs.tgz"
  cp -f "$OUT/reproduce.log" "$PACK/" 2>/dev/null
}
# when the trainings end in time, the evaluations follow (packed too) and the report is written
timeout $((LIMIT - 25)) python -m agcp_mj.cli rl reproduce --out "$OUT" --results "$OUT/RESULTS.md" \
  --workers "${WORKERS:-15}" --threads 1 --no-progress "$@" >>"$OUT/reproduce.log" 2>&1 &
while [ -n "$(jobs -r)" ]; do
  sleep 30
  pack
done
wait
echo "end at $(($(date +%s) - T0)) s"
tail -n 5 "$OUT/reproduce.log"
echo "$(find "$OUT/runs" -name last.pt | wc -l) runs with a checkpoint"
pack
ls -la "$PACK"
