"""Record decision-env traces from live mode (seeded, resumable). Same as ``agcp traces record``.

python tools/gen_traces.py --model assets/models/perception_attention.pt --out assets/traces/attention \
    --episodes 8 --device cuda --lidar.device cuda:0
"""

import tyro

from agcp_mj.env.config import TraceGenCfg
from agcp_mj.env.record import generate_traces

if __name__ == "__main__":
    generate_traces(tyro.cli(TraceGenCfg))
