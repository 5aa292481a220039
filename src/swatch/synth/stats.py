"""Statistics and contact sheets to judge procedural materials against real ones
(docs/design.md §5.1).

The functions summarise a list of :class:`~swatch.maps.Svbrdf` by the distributions that matter
for a prior: albedo luminance (sRGB-encoded, as people judge it), colour saturation, roughness,
specular level and surface tilt. ``python -m tools.synth_stats`` (from the repository root)
compares generated and real materials in a Markdown table.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.maps import Svbrdf, encode_normal, luminance, normal_slope_degrees
from swatch.outputs import write_bytes

__all__ = [
    "LUMINANCE_BINS",
    "compare_table",
    "contact_sheet",
    "map_statistics",
    "per_material_statistics",
]

LUMINANCE_BINS = 10
_PERCENTILES = (5, 25, 50, 75, 95)
_MAX_SAMPLES = 400_000  # pooled pixels kept per statistic (quantile cost)


def _pool(values: list[torch.Tensor], generator: torch.Generator) -> torch.Tensor:
    flat = torch.cat([v.reshape(-1) for v in values]).float()
    if flat.numel() > _MAX_SAMPLES:
        idx = torch.randint(0, flat.numel(), (_MAX_SAMPLES,), generator=generator)
        flat = flat[idx]
    return flat


def _percentiles(x: torch.Tensor) -> dict[str, float]:
    q = torch.tensor([p / 100 for p in _PERCENTILES])
    vals = torch.quantile(x, q)
    return {f"p{p}": float(v) for p, v in zip(_PERCENTILES, vals, strict=True)}


def per_material_statistics(m: Svbrdf) -> dict[str, float]:
    """Scalar summaries of each material of a batch-1 Svbrdf (means and spreads)."""
    lum = linear_to_srgb(luminance(m.diffuse))
    d = m.diffuse
    sat = (d.amax(1) - d.amin(1)) / d.amax(1).clamp_min(1e-4)
    return {
        "albedo_mean": float(lum.mean()),
        "albedo_std": float(lum.std()),
        "saturation": float(sat.mean()),
        "roughness_mean": float(m.roughness.mean()),
        "roughness_std": float(m.roughness.std()),
        "specular_mean": float(m.specular.mean()),
        "tilt_mean": float(normal_slope_degrees(m.normal).mean()),
    }


def map_statistics(
    materials: Sequence[Svbrdf], seed: int = 0
) -> dict[str, dict[str, float] | list[float]]:
    """Pooled per-pixel and per-material statistics of a set of materials.

    Args:
        materials: any number of Svbrdf (any batch sizes and resolutions).
        seed: seed of the pixel subsampling used for quantiles.

    Returns:
        A dict with ``albedo_hist`` (fraction of pixels per sRGB-luminance bin of width 0.1),
        percentile dicts ``albedo_srgb``, ``saturation``, ``roughness``, ``specular``,
        ``tilt_deg``, and ``per_material`` (medians over materials of
        :func:`per_material_statistics`).
    """
    if len(materials) == 0:
        raise SwatchError("map_statistics needs at least one material")
    gen = torch.Generator().manual_seed(seed)
    singles = [m.index(i) for m in materials for i in range(m.batch)]
    lum = [linear_to_srgb(luminance(m.diffuse)) for m in singles]
    sat = [
        (m.diffuse.amax(1) - m.diffuse.amin(1)) / m.diffuse.amax(1).clamp_min(1e-4) for m in singles
    ]
    rough = [m.roughness for m in singles]
    spec = [m.specular.mean(1) for m in singles]
    tilt = [normal_slope_degrees(m.normal) for m in singles]
    lum_all = _pool(lum, gen)
    hist = torch.histc(lum_all, bins=LUMINANCE_BINS, min=0.0, max=1.0)
    per = [per_material_statistics(m) for m in singles]
    per_median = {k: float(torch.tensor([p[k] for p in per]).median()) for k in per[0]}
    return {
        "count": float(len(singles)),
        "albedo_hist": (hist / hist.sum()).tolist(),
        "albedo_srgb": _percentiles(lum_all),
        "saturation": _percentiles(_pool(sat, gen)),
        "roughness": _percentiles(_pool(rough, gen)),
        "specular": _percentiles(_pool(spec, gen)),
        "tilt_deg": _percentiles(_pool(tilt, gen)),
        "per_material": per_median,
    }


def compare_table(columns: dict[str, dict]) -> str:
    """A Markdown table with one column per statistics dict from :func:`map_statistics`."""
    names = list(columns)
    lines = ["| statistic | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]

    def row(label: str, values: list[str]) -> None:
        lines.append(f"| {label} | " + " | ".join(values) + " |")

    row("materials", [f"{int(columns[n]['count'])}" for n in names])
    for key in ("albedo_srgb", "saturation", "roughness", "specular", "tilt_deg"):
        for p in _PERCENTILES:
            row(f"{key} p{p}", [f"{columns[n][key][f'p{p}']:.3f}" for n in names])
    for b in range(LUMINANCE_BINS):
        lo, hi = b / LUMINANCE_BINS, (b + 1) / LUMINANCE_BINS
        row(
            f"albedo hist [{lo:.1f},{hi:.1f})",
            [f"{columns[n]['albedo_hist'][b]:.3f}" for n in names],
        )
    for key in columns[names[0]]["per_material"]:
        row(f"median per-material {key}", [f"{columns[n]['per_material'][key]:.3f}" for n in names])
    return "\n".join(lines)


# ---------------------------------------------------------------------- contact sheet
def contact_sheet(
    materials: Sequence[Svbrdf],
    thumb: int = 128,
    seed: int = 0,
    labels: Sequence[str] | None = None,
) -> torch.Tensor:
    """An sRGB image ``[3, H, W]`` in [0, 1]: one row per material, columns normal, diffuse,
    roughness, specular and a render under the ambient input scene.

    Args:
        materials: batch-1 (or batched) Svbrdf.
        thumb: side of each cell in pixels.
        seed: seed of the renders' random light.
        labels: unused placeholder for API stability (file names carry the labels).
    """
    from swatch.render import render_input

    del labels
    gen = torch.Generator().manual_seed(seed)
    rows = []
    for m in materials:
        for i in range(m.batch):
            s = (
                m.index(i).resize(thumb, thumb)
                if (m.height, m.width) != (thumb, thumb)
                else m.index(i)
            )
            with torch.no_grad():
                img = render_input(m.index(i), gen, noise=False).clamp(0, 1)
            img = (
                F.interpolate(img, size=(thumb, thumb), mode="area")
                if img.shape[-1] != thumb
                else img
            )
            cells = [
                encode_normal(s.normal),
                linear_to_srgb(s.diffuse),
                s.roughness.expand(-1, 3, -1, -1),
                linear_to_srgb(s.specular),
                linear_to_srgb(img),
            ]
            rows.append(torch.cat(cells, dim=3))
    return torch.cat(rows, dim=2)[0].clamp(0, 1)


def save_png(image: torch.Tensor, path: Path) -> None:
    """Write an sRGB ``[3, H, W]`` image in [0, 1] as an 8-bit PNG, atomically."""
    import numpy as np
    from PIL import Image

    arr = (image.permute(1, 2, 0).numpy() * 255 + 0.5).clip(0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    write_bytes(path, buf.getvalue(), force=True)


# ---------------------------------------------------------------------- script
_IMAGE_EXT = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr"}


def _candidate_folders(root: Path) -> list[Path]:
    """Folders under ``root`` that hold image files (each possibly one material)."""
    out = []
    for d in sorted({p.parent for p in root.rglob("*") if p.suffix.lower() in _IMAGE_EXT}):
        out.append(d)
    return out


def load_real(root: Path, size: int) -> tuple[list[Svbrdf], list[str]]:
    """Every material under ``root`` that :mod:`swatch.readers` reads: material folders, and
    Deschaintre strip files (K materials each). Photos and partial sets are skipped."""
    from swatch.readers import load_exemplars, load_material

    mats, names = [], []
    for folder in _candidate_folders(root):
        try:
            mats.append(load_material(folder, size=size))
            names.append(str(folder.relative_to(root)))
            continue
        except SwatchError:
            pass
        for f in sorted(folder.iterdir()):
            if f.suffix.lower() not in _IMAGE_EXT:
                continue
            try:
                strip = load_exemplars(f, size=size)
            except SwatchError:
                continue
            mats.extend(strip)
            names.extend(f"{f.relative_to(root)}[{k}]" for k in range(len(strip)))
    return mats, names
