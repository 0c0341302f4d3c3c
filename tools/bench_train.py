"""Training-speed benchmark (table + JSON). Same as ``agcp bench train``.

python tools/bench_train.py --train.threads 2 --out docs/bench/train_cpu.json
"""

import tyro

from agcp_mj.bench.config import TrainBenchCfg
from agcp_mj.bench.train import run_train_bench

if __name__ == "__main__":
    run_train_bench(tyro.cli(TrainBenchCfg))
