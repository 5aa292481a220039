"""Patch maps refined to re-render the photo under the fitted light (docs/decisions.md).

    python examples/experiments/patch_photo_fit.py MATERIAL_DIR PHOTO_PX "lam=3/1,iters=150,free=nd"

Adam on the per-pixel maps (tanh-encoded; ``free`` picks n, d, r, s) minimising the squared log
difference between the photo and their render under the patch method's fitted point light,
plus ``lam`` × the squared distance to the patch maps. One JSON line per ``lam``.
"""

import json
import sys
import time

import torch

from swatch.eval.metrics import all_metrics
from swatch.eval.protocol import make_case
from swatch.maps import Svbrdf
from swatch.materials import load_material
from swatch.methods.patch import PatchConfig, _light, patch_transfer
from swatch.render.scenes import INPUT_LIGHT_INTENSITY, SKY_DOME_FACTOR, render_point_light

torch.set_num_threads(2)
path, size = sys.argv[1], int(sys.argv[2])
opts = dict(
    kv.split("=") for kv in (sys.argv[3].split(",") if len(sys.argv) > 3 and sys.argv[3] else [])
)
lighting = opts.get("lighting", "ambient")
seed = int(opts.get("seed", 0))
lams = [float(x) for x in opts.get("lam", "0.1").split("/")]
iters = int(opts.get("iters", 200))
free = opts.get("free", "nd")
mask = torch.zeros(1, 9, 1, 1)
for c in free:
    mask[:, {"n": [0, 1], "d": [2, 3, 4], "r": [5], "s": [6, 7, 8]}[c]] = 1
lr = float(opts.get("lr", 0.02))
gt = load_material(path)
name = path.rstrip("/").split("/")[-1]
case = make_case(name, gt, size, seed=seed, lighting=lighting)
ex = [e.index(i) for e in case.exemplars for i in range(e.batch)]


def emit(cond, pred, **kw):
    r = {"material": name, "lighting": lighting, "seed": seed, "cond": cond} | kw
    r |= {k: round(v, 5) for k, v in all_metrics(pred, case.gt).items()}
    print(json.dumps(r), flush=True)


info = {}
patch = patch_transfer(case.photo, ex, PatchConfig(seed=seed), info=info)
emit("patch", patch)
pos, logexp = info["fitted_light"]["position"], info["fitted_light"]["log_exposure"]
light = _light(torch.tensor(pos), INPUT_LIGHT_INTENSITY)
target = torch.log(case.photo.clamp(0, 1) + 0.01)
enc0 = patch.to_network().clamp(-0.999, 0.999)
for lam in lams:
    pre = torch.atanh(enc0).clone().requires_grad_(True)
    opt = torch.optim.Adam([pre], lr=lr)
    t = time.perf_counter()
    for _ in range(iters):
        cur = torch.atanh(enc0) * (1 - mask) + pre * mask
        m = Svbrdf.from_network(torch.tanh(cur))
        r = render_point_light(m, light, diffuse_boost=SKY_DOME_FACTOR)[:, 0] * torch.exp(
            torch.tensor(logexp)
        )
        loss = ((torch.log(r.clamp(0, 1) + 0.01) - target) ** 2).mean() + lam * (
            ((torch.tanh(cur) - enc0) ** 2) * mask
        ).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    cur = torch.atanh(enc0) * (1 - mask) + pre * mask
    emit(
        "photofit",
        Svbrdf.from_network(torch.tanh(cur)).detach(),
        free=free,
        lam=lam,
        iters=iters,
        s=round(time.perf_counter() - t, 1),
    )
