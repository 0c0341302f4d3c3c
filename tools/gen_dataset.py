"""Records a perception dataset from the live simulator. Same as ``agcp perception record``.

python tools/gen_dataset.py --out outputs/dataset --episodes 20 [--world.traffic.num-background 30 ...]
"""

import tyro

from agcp_mj.perception.config import DatasetCfg
from agcp_mj.perception.dataset import generate_dataset

if __name__ == "__main__":
    generate_dataset(tyro.cli(DatasetCfg))
