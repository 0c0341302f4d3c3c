"""Train HPPO-AT on traces. Same as ``agcp train``.

python -m train.hppo --iterations 100 --out outputs/train/hppo-at
"""

import tyro

from agcp_mj.rl.train import TrainCfg, train_hierarchical

if __name__ == "__main__":
    train_hierarchical(tyro.cli(TrainCfg))
