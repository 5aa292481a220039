"""Effect of ``--exposure auto`` on a photo exposed at −1, 0 and +1 EV.

    python examples/exposure_check.py ../shared/data/ambientcg_via_renderer_rs/Bricks102_1K-JPG \\
        [--iterations 0] [--photo-size 1024] [--json exposure.json]

The photo is the material rendered under the ambient scene; it is then scaled by 2^EV (and
clipped, as a camera would). For each EV: the gain ``auto`` applies, and the diffuse RMSE of the
transfer with ``--exposure auto`` and ``--exposure none`` (pre-trained net unless --iterations).
``--json`` also writes the rows (read by tools/make_results.py).
"""

import argparse
import json
import os
from pathlib import Path

from swatch.eval.metrics import map_rmse
from swatch.eval.protocol import make_case
from swatch.pipeline import exposure_gain, run_transfer
from swatch.readers import load_material

ap = argparse.ArgumentParser()
ap.add_argument("material")
ap.add_argument("--iterations", type=int, default=0)
ap.add_argument("--photo-size", type=int, default=1024)
ap.add_argument("--json", help="also write the rows here")
args = ap.parse_args()
case = make_case("m", load_material(args.material), args.photo_size, 256, 1, 0)
print("| EV | auto gain (ideal 2^-EV) | diffuse RMSE auto | diffuse RMSE none |")
print("|---|---|---|---|")
rows = []
for ev in (-1, 0, 1):
    photo = (case.photo * 2.0**ev).clamp(0, 1)
    gain = exposure_gain("auto", photo, case.exemplars)
    row = {"ev": ev, "gain": gain, "ideal_gain": 2.0**-ev}
    for mode in ("auto", "none"):
        r = run_transfer(
            photo,
            case.exemplars,
            iterations=args.iterations,
            do_finetune=args.iterations > 0,
            exposure=mode,
        )
        row[f"diffuse_rmse_{mode}"] = map_rmse(r.svbrdf, case.gt)["diffuse"]
    rows.append(row)
    cells = [f"{ev:+d}", f"{gain:.3f} ({2.0**-ev:.3f})"]
    cells += [f"{row['diffuse_rmse_auto']:.4f}", f"{row['diffuse_rmse_none']:.4f}"]
    print("| " + " | ".join(cells) + " |", flush=True)
if args.json:
    doc = {
        "material": args.material,
        "photo_size": args.photo_size,
        "iterations": args.iterations,
        "rows": rows,
    }
    out = Path(args.json)
    tmp = out.with_name(f".{out.name}.partial")
    tmp.write_text(json.dumps(doc, indent=2))
    os.replace(tmp, out)  # never leave a half-written JSON that looks cached
