"""Decision-env benchmark (table + JSON). Same as ``agcp bench env``.

python tools/bench_env.py                                # CPU: trace mode at 1, 256, 4096 envs; live, 1 world
python tools/bench_env.py --device cuda --envs 1 4096 65536 --live-slots 20     # on a GPU
"""

import tyro

from agcp_mj.bench.config import EnvBenchCfg
from agcp_mj.bench.env import run_env_bench

if __name__ == "__main__":
    run_env_bench(tyro.cli(EnvBenchCfg))
