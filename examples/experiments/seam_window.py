"""Tile blending window experiment (docs/decisions.md): the plain Gaussian against the one
lowered to 0 at the tile edge, seam ratio against the shifted-grid reference.

    python examples/experiments/seam_window.py MATERIAL_DIR [...]

"gauss" is the plain Gaussian of the authors' code (0.044 at the edge; docs/design.md §7.2),
"zero_edge" the shipped window.
"""

import sys

import torch

import swatch.tiling as T
from swatch.eval.protocol import make_case, run_condition, shifted_prediction
from swatch.materials import load_material

torch.set_num_threads(1)


def orig(tile, sigma=0.2, dtype=torch.float32):
    u = torch.linspace(0, 1, tile, dtype=torch.float64)
    g = torch.exp(-0.5 * ((u - 0.5) / sigma) ** 2)
    return (g[:, None] * g[None, :]).to(dtype)


def zero_edge(tile, sigma=0.2, dtype=torch.float32):
    u = torch.linspace(0, 1, tile, dtype=torch.float64)
    g = torch.exp(-0.5 * ((u - 0.5) / sigma) ** 2)
    g = (g - g[0]) / (1 - g[0])
    return (g[:, None] * g[None, :]).to(dtype)


for path in sys.argv[1:]:
    case = make_case(path, load_material(path), 1024)
    out = []
    for name, fn in (("gauss", orig), ("zero_edge", zero_edge)):
        T.gaussian_window = fn
        pred, s, res = run_condition(case, "pretrained", 0)
        sh = shifted_prediction(res)
        out.append(
            f"{name} d {T.seam_ratio(pred.diffuse, reference=sh.diffuse):.3f} n {T.seam_ratio(pred.normal, reference=sh.normal):.3f} r {T.seam_ratio(pred.roughness, reference=sh.roughness):.3f}"
        )
    print(path.split("/")[-1], " | ".join(out), flush=True)
