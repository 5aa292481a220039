"""A refiner net on top of the patch method, fine-tuned on the exemplars (docs/decisions.md).

    python examples/experiments/patch_refiner.py MATERIAL_DIR PHOTO_PX STEPS THREADS [lr=1e-4,...]

A from-scratch U-Net reads the log photo and the patch maps (12 channels) and outputs a
residual on the patch maps (zero-initialised: step 0 is the patch result). Training crops come
from the exemplar, with patch maps computed for each quadrant from the other three (leave-out),
augmented together with the ground truth. Prints one JSON line per scored step, plus the
refiner's score on the exemplar's own render (the training distribution).
"""

import json
import sys
import time

import torch

from swatch.augment import exemplar_sample
from swatch.color import log_encode
from swatch.eval.metrics import all_metrics
from swatch.eval.protocol import make_case
from swatch.maps import Svbrdf
from swatch.materials import load_material
from swatch.methods.patch import PatchConfig, patch_transfer
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.render.scenes import render_input, sample_loss_views
from swatch.train.finetune import prepare_exemplars
from swatch.train.losses import make_loss

torch.set_num_threads(int(sys.argv[4]) if len(sys.argv) > 4 else 2)
path, size = sys.argv[1], int(sys.argv[2])
steps = [int(s) for s in sys.argv[3].split(",")]
opts = dict(
    kv.split("=") for kv in (sys.argv[5].split(",") if len(sys.argv) > 5 and sys.argv[5] else [])
)
lighting = opts.get("lighting", "ambient")
seed = int(opts.get("seed", 0))
ngf = int(opts.get("ngf", 16))
lr = float(opts.get("lr", 3e-4))
grid = int(opts.get("grid", 2))
gt = load_material(path)
name = path.rstrip("/").split("/")[-1]
case = make_case(name, gt, size, seed=seed, lighting=lighting)
ex = [e.index(i) for e in case.exemplars for i in range(e.batch)]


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


t = time.perf_counter()
patch = patch_transfer(case.photo, ex, PatchConfig(seed=seed))
emit("patch", patch, secs=round(time.perf_counter() - t, 1))

# leave-out patch maps of each exemplar
t = time.perf_counter()
g = torch.Generator().manual_seed(seed)
stacked = []
for e in prepare_exemplars(ex, 256):
    with torch.no_grad():
        photo_e = render_input(e, g, augment=False)
    H, W = e.height, e.width
    ys = [round(i * H / grid) for i in range(grid + 1)]
    xs = [round(i * W / grid) for i in range(grid + 1)]
    out = e.clone()
    for i in range(grid):
        for j in range(grid):
            y0, y1, x0, x1 = ys[i], ys[i + 1], xs[j], xs[j + 1]
            lib = []
            if y0 > 0:
                lib.append(e.crop(0, 0, y0, W))
            if y1 < H:
                lib.append(e.crop(y1, 0, H - y1, W))
            if x0 > 0:
                lib.append(e.crop(y0, 0, y1 - y0, x0))
            if x1 < W:
                lib.append(e.crop(y0, x1, y1 - y0, W - x1))
            p = patch_transfer(
                photo_e[:, :, y0:y1, x0:x1], [part.clone() for part in lib], PatchConfig(seed=seed)
            )
            for n, tsr in out.items():
                tsr[:, :, y0:y1, x0:x1] = getattr(p, n)
    stacked.append(Svbrdf.cat([e, out]))
print(json.dumps({"leaveout_s": round(time.perf_counter() - t, 1)}), flush=True)

torch.manual_seed(seed)
net = SvbrdfUNet(NetConfig(ngf=ngf, in_channels=12))
with torch.no_grad():
    net.out_up.conv2.weight.zero_()
    net.out_inject.weight.zero_()


def refine(net, photo_lin, pmaps):
    enc = pmaps.to_network().clamp(-0.999, 0.999)
    x = torch.cat([log_encode(photo_lin), enc], 1)
    d = net(x)
    pre = torch.atanh(enc) + torch.atanh(d.clamp(-0.999999, 0.999999))
    return Svbrdf.from_network(torch.tanh(pre))


opt = torch.optim.Adam(net.parameters(), lr=lr, betas=(0.5, 0.999))
loss_fn = make_loss()
gg = torch.Generator().manual_seed(seed)
t0 = time.perf_counter()
net.train()
for step in range(1, max(steps) + 1):
    both = exemplar_sample(stacked, 256, gg, True, (0.5, 2.0), True, 0.1)
    target, pm = both.index(0), both.index(1)
    with torch.no_grad():
        photo = render_input(target, gg)
    pred = refine(net, photo, pm)
    views = sample_loss_views(1, gg, 3, 6)
    terms = loss_fn(pred, target, views, True, 3, 1.0)
    opt.zero_grad(set_to_none=True)
    terms.total.backward()
    opt.step()
    if step in steps:
        net.eval()
        with torch.no_grad():
            pred = refine(net, case.photo, patch)
            # training-distribution check: the exemplar's own render with its leave-out maps
            e_gt, e_pm = stacked[0].index(0), stacked[0].index(1)
            pe = refine(
                net, render_input(e_gt, torch.Generator().manual_seed(99), augment=False), e_pm
            )
        emit("refiner", pred, step, round(time.perf_counter() - t0, 1))
        r = {k: round(v, 5) for k, v in all_metrics(pe, e_gt).items()}
        r0 = {k: round(v, 5) for k, v in all_metrics(e_pm, e_gt).items()}
        print(
            json.dumps(
                {
                    "train_dist_refined": r["render_rmse"],
                    "train_dist_leaveout_patch": r0["render_rmse"],
                    "n": r["normal"],
                    "n0": r0["normal"],
                }
            ),
            flush=True,
        )
        net.train()
