"""Datasets, pretraining, attention and max-fusion training, held-out evaluation and export of the shipped
perception checkpoints, resumable stage by stage. Same as ``agcp perception pipeline``.

On the GPU machine (see docs/perception.md for the exact calls):
python tools/perception_pipeline.py --lidar-device cuda:0 --workers 16 --deadline-s 540
"""

import tyro

from agcp_mj.perception.config import PipelineCfg
from agcp_mj.perception.pipeline import run_pipeline

if __name__ == "__main__":
    run_pipeline(tyro.cli(PipelineCfg))
