"""Physics benchmark of the default world (table + JSON). Same as ``agcp bench``.

python tools/bench_physics.py [--slots 100] [--repeats 3] [--out outputs/bench/physics.json]
"""

import tyro

from agcp_mj.bench.config import PhysicsBenchCfg
from agcp_mj.bench.physics import run_physics_bench

if __name__ == "__main__":
    run_physics_bench(tyro.cli(PhysicsBenchCfg))
