"""Seam ratio and map error of the shipped prior at several tile overlaps (docs/decisions.md).

    python examples/experiments/overlap_seams.py MATERIAL_DIR [...]

1024-px ambient render of each material, ONNX Runtime on one thread, tiles of 512 px with
overlap 256 / 128 / 64 / 32; the seam ratio is taken against a grid shifted by half a stride.
"""

import json
import sys
import time

import torch

from swatch.color import log_encode
from swatch.eval.metrics import all_metrics
from swatch.eval.protocol import make_case
from swatch.materials import load_material
from swatch.net.runtime import onnx_predictor
from swatch.pipeline import load_network
from swatch.tiling import predict_tiled, seam_ratio

torch.set_num_threads(1)
model, _ = load_network(None, "prior", 0, "cpu")
model.eval()
pred_fn = onnx_predictor(model, 512)
for path in sys.argv[1:]:
    gt = load_material(path)
    name = path.rstrip("/").split("/")[-1]
    case = make_case(name, gt, 1024, seed=0)
    enc = log_encode(case.photo.clamp(0, 1))
    for ov in (256, 128, 64, 32):
        t = time.process_time()
        p = predict_tiled(pred_fn, enc, 512, ov)
        cpu = time.process_time() - t
        sh = predict_tiled(pred_fn, enc, 512, ov, shift=(512 - ov) // 2)
        seams = {
            k: round(seam_ratio(getattr(p, k)[0], 512, ov, getattr(sh, k)[0]), 4)
            for k in ("normal", "diffuse", "roughness", "specular")
        }
        m = all_metrics(p, case.gt)
        print(
            json.dumps(
                {
                    "m": name,
                    "overlap": ov,
                    "cpu_s": round(cpu, 2),
                    "seam": seams,
                    "render": round(m["render_rmse"], 5),
                    "normal": round(m["normal"], 5),
                    "diffuse": round(m["diffuse"], 5),
                }
            ),
            flush=True,
        )
