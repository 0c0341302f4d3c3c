"""Trains the cooperative detector on a dataset from ``agcp gen-dataset``. Same as ``agcp train-perception``.

python -m train.perception --data outputs/dataset --out outputs/perception [--model.fusion max] [--init ...]

Resumes from ``<out>/last.pt`` when started again. The recipe of the shipped checkpoints (datasets,
pretraining, both fusions, evaluation, export) is ``tools/perception_pipeline.py``.
"""

import tyro

from agcp_mj.perception.config import PerceptionTrainCfg
from agcp_mj.perception.training import train

if __name__ == "__main__":
    print(train(tyro.cli(PerceptionTrainCfg)))
