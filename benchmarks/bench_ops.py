"""Micro-benchmarks of the speed-ups kept in the fine-tune loop, before vs after in
one run, with the largest difference of the results (the "evaluation unchanged" check).

    python benchmarks/bench_ops.py [--size 256] [--reps 20] [--threads 0] [--json FILE]
    python benchmarks/bench_ops.py --quick    # seconds: 64², 2 reps, loss not compiled

Rows:
* normalising normal maps: ``torch.nn.functional.normalize`` vs ``swatch.maps.normalize``
  (rsqrt of the squared norm);
* the full fine-tuning loss (9 renders of both SVBRDFs, MS-SSIM on 3 views, map L1) and its
  backward: eager vs ``torch.compile`` (``swatch.train.losses.make_loss``);
* MS-SSIM on all 9 loss views vs on 3 (a cost/quality trade-off, not a pure speed-up: its
  quality cost is measured by examples/design_choices.py).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from bench_net import format_facts, machine_facts, quick_defaults, write_json

from swatch.maps import Svbrdf, normalize
from swatch.render.scenes import sample_loss_views
from swatch.synth.procedural import generate
from swatch.train.losses import make_loss, svbrdf_loss


def timed(fn, reps: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--reps", type=int, default=20)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--no-compile", action="store_true", help="the 'compiled' loss runs eager")
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="smoke run: 64², 2 reps, no compile")
    args = p.parse_args()
    if args.quick:
        quick_defaults(args, size=64, reps=2, no_compile=True)
    if args.threads:
        torch.set_num_threads(args.threads)
    facts = machine_facts(args.threads or None)
    print(format_facts(facts))
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    note = "; --no-compile: the 'compiled' loss runs eager" if args.no_compile else ""
    print(f"medians of {args.reps} reps after 2 warm-ups, {args.size}² maps{note}\n")
    rows = []

    v = torch.randn(1, 3, args.size, args.size)
    before = timed(lambda: F.normalize(v, dim=1), args.reps * 5)
    after = timed(lambda: normalize(v), args.reps * 5)
    diff = float((F.normalize(v, dim=1) - normalize(v)).abs().max())
    rows.append(("normalise a normal map (forward)", before, after, diff))

    def fwd_bwd(fn):
        x = v.clone().requires_grad_(True)
        fn(x).sum().backward()

    before = timed(lambda: fwd_bwd(lambda x: F.normalize(x, dim=1)), args.reps * 5)
    after = timed(lambda: fwd_bwd(normalize), args.reps * 5)
    rows.append(("normalise a normal map (forward + backward)", before, after, diff))

    target = generate(7, size=args.size)
    pred0 = generate(8, size=args.size)
    g = torch.Generator().manual_seed(0)
    views = sample_loss_views(1, g)
    raw = torch.cat([pred0.normal, pred0.diffuse, pred0.roughness, pred0.specular], 1)

    def step(loss_fn, ssim_views: int = 3):
        x = raw.clone().requires_grad_(True)
        pred = Svbrdf(x[:, 0:3], x[:, 3:6], x[:, 6:7], x[:, 7:10])
        terms = loss_fn(pred, target, views, True, ssim_views, 1.0)
        terms.total.backward()
        return float(terms.total.detach())

    compiled = make_loss(not args.no_compile)
    before = timed(lambda: step(svbrdf_loss), args.reps)
    after = timed(lambda: step(compiled), args.reps)
    diff = abs(step(svbrdf_loss) - step(compiled))
    rows.append(("fine-tune loss + backward: eager → compiled", before, after, diff))
    # The fine-tune's default: only the nine renders compiled.
    renders = make_loss(compile_render=not args.no_compile)
    before = timed(lambda: step(svbrdf_loss), args.reps)
    after = timed(lambda: step(renders), args.reps)
    diff = abs(step(svbrdf_loss) - step(renders))
    rows.append(("fine-tune loss + backward: eager → renders compiled", before, after, diff))
    # The default (eager) loss, both settings timed here: MS-SSIM dominates it.
    before = timed(lambda: step(svbrdf_loss, 9), args.reps)
    after = timed(lambda: step(svbrdf_loss, 3), args.reps)
    rows.append(("eager loss + backward: MS-SSIM on 9 → 3 views", before, after, float("nan")))
    # The library's depthwise-convolution blur against the banded matrix products that
    # swatch.train.ssim swaps in (the shipped loss); same loss values up to rounding.
    import pytorch_msssim

    import swatch.train.losses as losses_module

    banded = losses_module.ms_ssim

    def library_ms_ssim(x, y, data_range=1.0):
        return pytorch_msssim.ms_ssim(x, y, data_range=data_range, size_average=True)

    for n_views in (3, 9):
        losses_module.ms_ssim = library_ms_ssim
        before = timed(lambda n=n_views: step(svbrdf_loss, n), args.reps)
        value_library = step(svbrdf_loss, n_views)
        losses_module.ms_ssim = banded
        after = timed(lambda n=n_views: step(svbrdf_loss, n), args.reps)
        diff = abs(step(svbrdf_loss, n_views) - value_library)
        label = f"eager loss + backward, MS-SSIM on {n_views}: depthwise blur → banded matmuls"
        rows.append((label, before, after, diff))

    # Candidates not adopted in the code (measured so the choice can be revisited).
    from swatch.net.unet import PRESETS, SvbrdfUNet

    torch.manual_seed(0)
    net = SvbrdfUNet(PRESETS["tiny" if args.quick else "compact"]).train()
    side = max(256, args.size)  # the U-Net needs multiples of 256
    x = torch.rand(1, 3, side, side) * 2 - 1

    def net_step(model, inp):
        model.zero_grad(set_to_none=True)
        model(inp).square().mean().backward()

    # Adam over the compact net's 95 tensors: a loop of per-tensor operations or one fused kernel.
    adam_diff = []
    for fused in (False, True):
        torch.manual_seed(0)
        model = SvbrdfUNet(net.config).train()
        model.load_state_dict(net.state_dict())
        net_step(model, x)
        opt = torch.optim.Adam(model.parameters(), lr=3e-4, betas=(0.5, 0.999), fused=fused)
        adam_diff.append(opt)
        adam_s = timed(opt.step, args.reps * 5)
        adam_diff[-1] = (adam_s, torch.cat([p.detach().flatten() for p in model.parameters()]))
    (before, w_loop), (after, w_fused) = adam_diff
    rows.append(
        ("Adam step: per tensor → fused", before, after, float((w_loop - w_fused).abs().max()))
    )

    before = timed(lambda: net_step(net, x), args.reps)
    net_cl = SvbrdfUNet(net.config).train()
    net_cl.load_state_dict(net.state_dict())
    net_cl = net_cl.to(memory_format=torch.channels_last)
    x_cl = x.contiguous(memory_format=torch.channels_last)
    after = timed(lambda: net_step(net_cl, x_cl), args.reps)
    with torch.no_grad():
        torch.manual_seed(1)
        ya = net.eval()(x)
        torch.manual_seed(1)
        yb = net_cl.eval()(x_cl)
    rows.append(
        (
            "net forward + backward: contiguous → channels-last (candidate, not adopted)",
            before,
            after,
            float((ya - yb).abs().max()),
        )
    )
    net.eval()
    with torch.no_grad():
        before = timed(lambda: net(x), args.reps)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            after = timed(lambda: net(x), max(1, args.reps // 4), warmup=1)
            yb = net(x).float()
    rows.append(
        (
            "net forward: fp32 → bf16 autocast (candidate, not adopted)",
            before,
            after,
            float((net(x) - yb).abs().max()),
        )
    )

    print("| operation | before s | after s | speed-up | max abs difference |")
    print("|---|---|---|---|---|")
    for name, b, a, d in rows:
        dd = "— (different loss)" if d != d else f"{d:.1e}"
        print(f"| {name} | {b:.4f} | {a:.4f} | {b / a:.1f}× | {dd} |")
    doc = {"facts": facts, "argv": sys.argv, "size": args.size, "reps": args.reps}
    doc["compiled"] = not args.no_compile
    doc["rows"] = [
        {
            "operation": name,
            "before_s": b,
            "after_s": a,
            "speedup": b / a,
            "max_abs_diff": None if d != d else d,  # NaN: a different loss, nothing to compare
        }
        for name, b, a, d in rows
    ]
    write_json(args.json, doc)


if __name__ == "__main__":
    main()
