#!/usr/bin/env bash
# The benchmark's trace sets (`agcp traces suite`: urban 16 + 8 worlds, expressway-dense 8 + 4, both
# fusions, held-out sets first) recorded on one CUDA machine with the detectors in MODELS, resumable. The
# recording stops LIMIT_S seconds after the start; the finished episodes of each preset are packed into
# PACK_DIR/traces_<preset>.tgz, also every 20 s while it runs.
#
#   bash tools/cuda_traces.sh LIMIT_S PACK_DIR MODELS
#   environment: WORKERS=12 OUT=outputs/traces/benchmark SUITE_ARGS="" (more `agcp traces suite` options, e.g.
#                "--fusions attention --test-episodes 0 0 --slots 100" for the training sets of one fusion)
set -u
export PYTHONUNBUFFERED=1
T0=$(date +%s)
LIMIT=${1:?usage: bash tools/cuda_traces.sh LIMIT_S PACK_DIR MODELS}
PACK=${2:?usage: bash tools/cuda_traces.sh LIMIT_S PACK_DIR MODELS}
MODELS=${3:?usage: bash tools/cuda_traces.sh LIMIT_S PACK_DIR MODELS}
T=${OUT:-outputs/traces/benchmark}
mkdir -p "$PACK" "$T"
pack() {
  for p in urban expressway-dense; do
    ls -d "$T/${p}"_* >/dev/null 2>&1 && tar czf "$PACK/traces_$p.tgz.tmp" "$T/${p}"_* 2>/dev/null \
      && mv "$PACK/traces_$p.tgz.tmp" "$PACK/traces_$p.tgz"  # renamed when whole
  done
  cp -f "$T/suite.log" "$PACK/" 2>/dev/null
}
timeout $((LIMIT - 20)) python -m agcp_mj.cli traces suite --out "$T" --models "$MODELS" --device cuda \
  --lidar.device cuda:0 --workers "${WORKERS:-12}" --threads 1 --no-progress ${SUITE_ARGS:-} >>"$T/suite.log" 2>&1 &
while [ -n "$(jobs -r)" ]; do
  sleep 20
  pack
done
wait
echo "end at $(($(date +%s) - T0)) s"
tail -n 5 "$T/suite.log"
for d in "$T"/*/; do echo "$d $(find "$d" -name 'episode_*.npz' | wc -l) episodes"; done
pack
ls -la "$PACK"
