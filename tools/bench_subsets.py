"""AP of all 2^C partner subsets of one live slot: SubsetFuser against per-subset fusion (the anchor).
Same as ``agcp bench subsets``.

python tools/bench_subsets.py --threads 1 --out docs/bench/subsets_cpu.json
python tools/bench_subsets.py --device cuda --lidar-device cuda:0
"""

import tyro

from agcp_mj.bench.config import SubsetBenchCfg
from agcp_mj.bench.subsets import run_subset_bench

if __name__ == "__main__":
    run_subset_bench(tyro.cli(SubsetBenchCfg))
