"""Run by tests/train/pretrain/test_loop.py under torchrun: pre-train a few steps, dump this rank's weights."""

import os
import sys

from safetensors.torch import save_file

from swatch.train.pretrain.config import PretrainConfig
from swatch.train.pretrain.loop import pretrain

cfg = PretrainConfig.from_yaml(sys.argv[1])
result = pretrain(cfg)
rank = int(os.environ.get("RANK", "0"))
state = {k: v.contiguous() for k, v in result.model.state_dict().items()}
save_file(state, os.path.join(sys.argv[2], f"rank{rank}.safetensors"))
