"""Fine-tune map-term weight experiment (docs/decisions.md).

    python examples/experiments/map_weight.py MAP_WEIGHT STEPS LR MATERIAL_DIR [...]

Table-1 protocol: 1024-px ambient render of each material, one 256-px GT exemplar; prints the
metrics of one fine-tuned transfer per material as JSON lines.
"""

import json
import sys
import time

import torch

from swatch.eval.metrics import all_metrics
from swatch.eval.protocol import make_case, shifted_prediction
from swatch.materials import load_material
from swatch.pipeline import run_transfer
from swatch.tiling import seam_ratio
from swatch.train.finetune import FinetuneConfig

torch.set_num_threads(1)
mw, steps, lr = float(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
for path in sys.argv[4:]:
    case = make_case(path, load_material(path), 1024)
    t = time.perf_counter()
    res = run_transfer(
        case.photo,
        case.exemplars,
        finetune_config=FinetuneConfig(iterations=steps, map_weight=mw, lr=lr),
        exposure="none",
    )
    sec = time.perf_counter() - t
    m = all_metrics(res.svbrdf, case.gt)
    m["seam"] = seam_ratio(res.svbrdf.diffuse, reference=shifted_prediction(res).diffuse)
    print(
        json.dumps(
            {
                "mat": path.split("/")[-1],
                "mw": mw,
                "steps": steps,
                "lr": lr,
                **{k: round(v, 4) for k, v in m.items()},
                "s": round(sec),
            }
        ),
        flush=True,
    )
