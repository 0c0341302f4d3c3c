"""LiDAR benchmark (table + JSON). Same as ``agcp bench lidar``.

python tools/bench_lidar.py                                   # CPU: caster vs mj_multiRay vs mujoco_warp
python tools/bench_lidar.py --device cuda:0 --worlds 1 64 1024 --no-multiray   # on a GPU
"""

import tyro

from agcp_mj.bench.config import LidarBenchCfg
from agcp_mj.bench.lidar import run_lidar_bench

if __name__ == "__main__":
    run_lidar_bench(tyro.cli(LidarBenchCfg))
