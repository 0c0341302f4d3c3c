"""Encode / fuse timing of the detector on a live frame. Same as ``agcp bench perception``.

python tools/bench_perception.py [--device cuda --lidar-device cuda:0] [--model assets/models/...pt]
"""

import tyro

from agcp_mj.bench.config import PerceptionBenchCfg
from agcp_mj.bench.perception import run_perception_bench

if __name__ == "__main__":
    run_perception_bench(tyro.cli(PerceptionBenchCfg))
