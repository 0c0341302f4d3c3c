#!/usr/bin/env bash
# The heading-aware detectors of every preset on one CUDA machine: the datasets of the expressway,
# expressway-dense and urban presets recorded once (GPU LiDAR), then the full config and the CPU config
# trained at the same time from them (`agcp perception pipeline --balance-types --turn-deg 180 --model.yaw axis`, both
# fusions each), evaluated per preset and exported. Resumable: run it again on the same machine and it
# carries on. The trainings checkpoint and stop LIMIT_S seconds after the start; what exists then (exports,
# evaluations, checkpoints, logs) is packed into PACK_DIR/detectors.tgz, also every 20 s while they run.
#
#   bash tools/cuda_detectors.sh LIMIT_S PACK_DIR
#   environment: EPISODES=24 TEST_EPISODES=4 PRETRAIN=2000 COOP=1500 WORKERS=16 LIDAR=cuda:0 DEVICE=cuda
#                SLOTS=100 ROOT=outputs CONFIGS="full cpu" (the configs to train; small values and LIDAR=cpu
#                DEVICE=cpu try it on a CPU)
set -u
export PYTHONUNBUFFERED=1
T0=$(date +%s)
LIMIT=${1:?usage: bash tools/cuda_detectors.sh LIMIT_S PACK_DIR}
PACK=${2:?usage: bash tools/cuda_detectors.sh LIMIT_S PACK_DIR}
ROOT=${ROOT:-outputs}
FULL=$ROOT/detectors_full
CPU=$ROOT/detectors_cpu
mkdir -p "$PACK" "$ROOT"
left() { echo $((LIMIT - ($(date +%s) - T0))); }
elapsed() { echo $(($(date +%s) - T0)); }
CPU_PILLAR_M=0.8
CPU_MODEL="--model.grid.pillar-m $CPU_PILLAR_M --model.channels 32 --model.widths 32 64 --model.depth 2 --model.up-channels 32"
COMMON="--presets expressway expressway-dense urban --data.episodes ${EPISODES:-24} --data.workers ${WORKERS:-16}
  --data.lidar.device ${LIDAR:-cuda:0} --data.slots-per-episode ${SLOTS:-100} --test-episodes ${TEST_EPISODES:-4}
  --pretrain-steps ${PRETRAIN:-2000} --coop-steps ${COOP:-1500} --batch-frames 4 --balance-types --turn-deg 180 --model.yaw axis
  --device ${DEVICE:-cuda} --no-progress"
AGCP="python -m agcp_mj.cli"
(nvidia-smi --query-gpu=name,memory.total --format=csv; nproc; free -g) >"$PACK/machine.txt" 2>&1

pack() {  # to a temporary name, then renamed: a stop in the middle leaves the last whole tarball
  # shellcheck disable=SC2046
  tar czf "$PACK/detectors.tgz.tmp" $(ls -d $FULL/export $CPU/export $FULL/eval_*.json $CPU/eval_*.json \
    $FULL/*/metrics.jsonl $CPU/*/metrics.jsonl $FULL/*/model.pt $CPU/*/model.pt $ROOT/detectors_*.log 2>/dev/null) \
    2>/dev/null && mv "$PACK/detectors.tgz.tmp" "$PACK/detectors.tgz"
}

# 1. the datasets, once (the full-config pipeline records them; its deadline of 1 s stops it after that)
if [ ! -f "$FULL/datasets.done" ]; then
  echo "datasets from $(elapsed) s"
  # shellcheck disable=SC2086
  $AGCP perception pipeline --root $FULL --export $FULL/export $COMMON --deadline-s 1 >"$ROOT/detectors_datasets.log" 2>&1 \
    && touch "$FULL/datasets.done"
  echo "datasets done at $(elapsed) s"
  tail -n 3 "$ROOT/detectors_datasets.log"
fi
[ -f "$FULL/datasets.done" ] || { pack; exit 1; }

CONFIGS=${CONFIGS:-full cpu}
# 2. the CPU config reads the same episodes: only the pillar size of its grid differs in meta.json, and the
#    recording does not depend on it (the ground truth uses the grid's extent)
case " $CONFIGS " in *" cpu "*) python - "$FULL" "$CPU" "$CPU_PILLAR_M" <<'PY'
import json, os, sys
from pathlib import Path
full, cpu, pillar_m = Path(sys.argv[1]), Path(sys.argv[2]), float(sys.argv[3])
for split in ("train", "test"):
    for src in sorted((full / f"dataset_{split}").iterdir()):
        dst = cpu / f"dataset_{split}" / src.name
        dst.mkdir(parents=True, exist_ok=True)
        meta = json.loads((src / "meta.json").read_text())
        meta["config"]["grid"]["pillar_m"] = pillar_m
        (dst / "meta.json").write_text(json.dumps(meta, indent=2))
        for f in src.glob("episode_*.npz"):
            if not (dst / f.name).exists():
                os.symlink(f.resolve(), dst / f.name)
PY
;; esac

# 3. the configs at once, each training both fusions in parallel. The threads of the machine are shared out
#    (two processes per config): two pipelines with torch's default (every core each) spent 390 s loading the
#    1,440 frames a training reads, one alone with 8 threads 40 s.
N=$(echo $CONFIGS | wc -w)
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-$(( $(nproc) / (2 * N) > 0 ? $(nproc) / (2 * N) : 1 ))}
L=$(left)
echo "trainings of $CONFIGS from $(elapsed) s, $L s left, $OMP_NUM_THREADS threads per process"
case " $CONFIGS " in *" full "*)
  # shellcheck disable=SC2086
  timeout $((L - 15)) $AGCP perception pipeline --root $FULL --export $FULL/export $COMMON --deadline-s $((L - 75)) \
    >>"$ROOT/detectors_full.log" 2>&1 &
;; esac
case " $CONFIGS " in *" cpu "*)
  # shellcheck disable=SC2086
  timeout $((L - 15)) $AGCP perception pipeline --root $CPU --export $CPU/export $COMMON $CPU_MODEL \
    --deadline-s $((L - 75)) >>"$ROOT/detectors_cpu.log" 2>&1 &
;; esac
while [ -n "$(jobs -r)" ]; do
  sleep 20
  pack
done
wait
echo "end at $(elapsed) s"
grep -h "\[pipeline\]" "$ROOT"/detectors_{full,cpu}.log 2>/dev/null | tail -n 12
tail -n 2 "$ROOT"/detectors_{full,cpu}.log 2>/dev/null
pack
ls -la "$PACK"
