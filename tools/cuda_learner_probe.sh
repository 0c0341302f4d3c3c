#!/usr/bin/env bash
# Does training a learner on CUDA pay on a many-core GPU machine? Times `agcp rl train --device cuda` in
# trace mode for one process alone, then for N processes sharing the GPU at once (the way `agcp rl reproduce
# --workers N --device cuda` runs them), and writes OUT/probe.json: the mean seconds per iteration after the
# first of each (the first holds CUDA's start-up). Compare with the same learner's iterations on one CPU core.
#
#   bash tools/cuda_learner_probe.sh OUT TRACES ALGO N ITERATIONS [more `agcp rl train` options]
#   environment: DEVICE=cuda (cpu to check the script on a machine without a GPU)
set -u
OUT=${1:?usage: bash tools/cuda_learner_probe.sh OUT TRACES ALGO N ITERATIONS [options]}
TRACES=${2:?}
ALGO=${3:?}
N=${4:?}
ITERATIONS=${5:?}
shift 5
mkdir -p "$OUT"
train() {  # seed, run folder, options
  local seed=$1 run=$2
  shift 2
  python -m agcp_mj.cli rl train --algo "$ALGO" --traces "$TRACES" --out "$run" --iterations "$ITERATIONS" \
    --seed "$seed" --device "${DEVICE:-cuda}" --threads 1 --no-progress "$@" >"$run.log" 2>&1
}
rm -rf "$OUT"/one "$OUT"/many_*
train 0 "$OUT/one" "${@}"
for i in $(seq 1 "$N"); do train "$i" "$OUT/many_$i" "${@}" & done
wait
python - "$OUT" "$N" "$ALGO" <<'EOF'
import json, statistics, sys
from pathlib import Path

out, n, algo = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
def per_iteration(run):
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()] if (run / "metrics.jsonl").exists() else []
    return statistics.mean(r["time_s"] for r in rows[1:]) if len(rows) > 1 else None
many = [per_iteration(out / f"many_{i}") for i in range(1, n + 1)]
done = [m for m in many if m is not None]
result = {"algo": algo, "one_s_per_iteration": per_iteration(out / "one"), "processes": n,
          "many_s_per_iteration": statistics.mean(done) if done else None, "many_finished": len(done)}
(out / "probe.json").write_text(json.dumps(result, indent=2))
print(json.dumps(result))
EOF
