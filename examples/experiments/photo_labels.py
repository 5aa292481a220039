"""Pseudo-label experiment: fine-tune with and without steps on the photo against patch-analogy
maps, and blends of the net with patch (tuning materials only).

    python examples/experiments/photo_labels.py MATERIAL PHOTO_PX STEPS "VARIANT;VARIANT" THREADS
"""

import json
import sys
import time

import torch

from swatch.color import log_encode
from swatch.eval.metrics import all_metrics
from swatch.eval.protocol import make_case
from swatch.materials import load_material
from swatch.methods.patch import PatchConfig, patch_transfer
from swatch.pipeline import load_network
from swatch.tiling import predict_tiled
from swatch.train.finetune import (
    FinetuneConfig,
    PhotoLabels,
    _lerp_svbrdf,
    finetune,
    match_confidence,
)

torch.set_num_threads(int(sys.argv[5]) if len(sys.argv) > 5 else 1)
path, size, steps, variants = (
    sys.argv[1],
    int(sys.argv[2]),
    [int(s) for s in sys.argv[3].split(",")],
    sys.argv[4].split(";"),
)
lighting = sys.argv[6] if len(sys.argv) > 6 else "ambient"
seed = int(sys.argv[7]) if len(sys.argv) > 7 else 0
gt = load_material(path)
name = path.rstrip("/").split("/")[-1]
case = make_case(name, gt, size, seed=seed, lighting=lighting)
ex = [e.index(i) for e in case.exemplars for i in range(e.batch)]
t = time.perf_counter()
m = {}
patch = patch_transfer(case.photo, ex, PatchConfig(seed=seed), match=m)
tp = time.perf_counter() - t
conf = match_confidence(m["distance"])


def emit(cond, pred, step=None, secs=None):
    r = {
        "material": name,
        "lighting": lighting,
        "seed": seed,
        "size": size,
        "cond": cond,
        "step": step,
    }
    r |= {k: round(v, 5) for k, v in all_metrics(pred, case.gt).items()}
    r["s"] = secs
    print(json.dumps(r), flush=True)


emit("patch", patch, secs=round(tp, 1))
encoded = log_encode(case.photo.clamp(0, 1))
labels = PhotoLabels(encoded, patch, conf)
for var in variants:
    kv = dict(x.split("=") for x in var.split(",") if x)
    kv = {k: json.loads(v) for k, v in kv.items()}
    cfg = FinetuneConfig(iterations=max(steps), seed=seed).updated(**kv)
    model, _ = load_network(None, "prior", seed, "cpu")
    t0 = time.perf_counter()

    def snap(step, net):
        pred = predict_tiled(net.predict, encoded, 512, 256)
        tag = var or "ours"
        emit(tag, pred, step, round(time.perf_counter() - t0, 1))
        emit(tag + "|blend.5", _lerp_svbrdf(pred, patch, torch.full_like(conf, 0.5)), step)
        emit(tag + "|blendconf", _lerp_svbrdf(patch, pred, conf), step)

    finetune(model, ex, cfg, checkpoints=tuple(steps), on_checkpoint=snap, labels=labels)
