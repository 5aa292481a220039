"""How much relief should a prior draw? Damp its normal channels and measure.

A net that reads relief from one photo can be right about its sign and wrong about its size:
where the photo leaves relief ambiguous, the RMSE-optimal answer is a *damped* reading.
:meth:`~swatch.net.unet.SvbrdfUNet.scale_relief_` multiplies the pre-tanh normal channels by
``g`` (an exact change of the last layer's weights). This prints normal, diffuse and
re-rendering RMSE per gain on materials drawn from the **training** stream (a pre-training
config's data under another seed), so a gain is chosen without the report's validation seeds;
``--write`` then stores the damped weights with the gain appended to the sidecar's stages.

Usage::

    python examples/experiments/normal_gain.py --weights weights/flash.safetensors \\
        --config configs/pretrain_flash_stage5.yaml --count 96 --gains 1 0.9 0.8 0.7 0.6
    python examples/experiments/normal_gain.py --weights STAGE5.safetensors \\
        --config configs/pretrain_flash_stage5.yaml --write 0.5 weights/flash.safetensors
"""

from __future__ import annotations

import argparse
import dataclasses

import torch

from swatch.eval.metrics import all_metrics
from swatch.net.weights import load_weights, save_weights
from swatch.train.pretrain.config import PretrainConfig
from swatch.train.pretrain.data import MaterialStream, render_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", required=True)
    ap.add_argument("--config", required=True, help="pre-training config whose data to draw")
    ap.add_argument("--count", type=int, default=96)
    ap.add_argument("--seed", type=int, default=1234, help="stream seed (not the run's own)")
    ap.add_argument("--gains", type=float, nargs="+", default=[1.0, 0.9, 0.8, 0.7, 0.6])
    ap.add_argument("--write", nargs=2, metavar=("GAIN", "OUT"), help="save damped weights")
    args = ap.parse_args()
    torch.set_num_threads(1)

    if args.write:
        gain, out = float(args.write[0]), args.write[1]
        model, info = load_weights(args.weights)
        model.scale_relief_(gain)
        meta = {
            k: v for k, v in info.items() if k not in ("format_version", "net", "dtype", "sha256")
        }
        meta["stages"] = [
            *meta.get("stages", []),
            {
                "relief_gain": gain,
                "how": f"normal_gain.py --gains on {args.count} materials of {args.config}'s "
                f"stream, seed {args.seed}",
            },
        ]
        meta["relief_gain"] = gain * float(info.get("relief_gain", 1.0))
        save_weights(model, out, metadata=meta, half=info.get("dtype") == "float16")
        print(f"wrote {out} (relief gain {meta['relief_gain']:g})")
        return

    cfg = dataclasses.replace(PretrainConfig.from_yaml(args.config), seed=args.seed, batch_size=1)
    stream = MaterialStream(cfg)
    g = torch.Generator().manual_seed(args.seed)
    cases = []
    for step in range(args.count):
        gt = stream.batch(step)
        cases.append((gt, render_scene(cfg.scene, gt, g, jitter=False)))

    for gain in args.gains:
        model, _ = load_weights(args.weights)
        model.eval().scale_relief_(gain)
        sums: dict[str, float] = {}
        with torch.no_grad():
            for gt, x in cases:
                for k, v in all_metrics(model.predict(x), gt).items():
                    sums[k] = sums.get(k, 0.0) + v / len(cases)
        print(
            f"gain {gain:.2f}: normal {sums['normal']:.5f}, diffuse {sums['diffuse']:.5f}, "
            f"render {sums['render_rmse']:.5f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
