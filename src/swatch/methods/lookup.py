"""Nearest-colour lookup: the instant per-pixel transfer method (``--method lookup``).

Every photo pixel copies the maps of the exemplar pixel whose appearance under the input scene
is nearest — log-encoded colour plus a 5×5 neighbourhood mean and local luminance contrast, so
texture and not only hue decides. It is a preview and the floor the other methods must beat.
"""

from __future__ import annotations

import time

import torch
import torch.nn.functional as F

from swatch.color import log_encode
from swatch.maps import Svbrdf, normalize
from swatch.methods.base import MethodOutput, TransferMethod, register
from swatch.render.lights import PointLight
from swatch.render.scenes import INPUT_LIGHT_DISTANCE, INPUT_LIGHT_INTENSITY, render_input
from swatch.shapes import check_shape

DATABASE_SIZE = 4096


def _nearest(db: torch.Tensor, q: torch.Tensor):
    """Index of each query row's nearest database row (exact L2), as a NumPy int64 array.

    FAISS's exact flat index (blocked matrix products): on 1 M queries against 4096 7-D entries
    1.7 s where SciPy's k-d tree took 14 s (2-core AMD EPYC), and FAISS is already a dependency.
    """
    import faiss
    import numpy as np

    index = faiss.IndexFlatL2(db.shape[1])
    index.add(np.ascontiguousarray(db.numpy(), dtype=np.float32))
    _, nearest = index.search(np.ascontiguousarray(q.numpy(), dtype=np.float32), 1)
    return nearest[:, 0].astype(np.int64)


def appearance_descriptor(linear: torch.Tensor) -> torch.Tensor:
    """``[1, 7, H, W]``: log-encoded RGB, its 5×5 mean, and 5×5 luminance standard deviation."""
    x = log_encode(linear)
    mean = F.avg_pool2d(F.pad(x, (2, 2, 2, 2), mode="replicate"), 5, 1)
    lum = x.mean(1, keepdim=True)
    lum_mean = F.avg_pool2d(F.pad(lum, (2, 2, 2, 2), mode="replicate"), 5, 1)
    lum_sq = F.avg_pool2d(F.pad(lum * lum, (2, 2, 2, 2), mode="replicate"), 5, 1)
    std = (lum_sq - lum_mean**2).clamp_min(0).sqrt()
    return torch.cat([x, mean, 2 * std], 1)


def reference_render(exemplar: Svbrdf) -> torch.Tensor:
    """The exemplar under the input scene's light straight above the plane (no noise)."""
    light = PointLight(
        torch.tensor([0.0, 0.0, INPUT_LIGHT_DISTANCE]).view(1, 1, 3),
        torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY),
    )
    return render_input(exemplar, None, light=light, augment=False, noise=False)


@torch.no_grad()
def nearest_colour_lookup(
    photo: torch.Tensor, exemplars: list[Svbrdf], seed: int = 0, info: dict | None = None
) -> Svbrdf:
    """Per-pixel nearest-neighbour copy of exemplar maps by appearance (see module docstring).

    Args:
        photo: linear ``[1, 3, H, W]``.
        exemplars: batch-1 materials.
        seed: which exemplar pixels enter the database (``DATABASE_SIZE`` in all).
        info: if given, ``info["source_exemplar"]`` is set to the ``[1, 1, H, W]`` index of the
            exemplar each pixel copied from.

    Returns:
        The photo-sized :class:`~swatch.maps.Svbrdf`.
    """
    check_shape(photo, "1,3,H,W", name="photo")
    if not exemplars:
        raise ValueError("exemplars must hold at least one material")
    g = torch.Generator().manual_seed(seed)
    feats, maps, source = [], [], []
    per = max(1, DATABASE_SIZE // len(exemplars))
    for e in exemplars:
        d = appearance_descriptor(reference_render(e))[0].flatten(1).T  # [N, 7]
        m = torch.cat([e.normal, e.diffuse, e.roughness, e.specular], 1)[0].flatten(1).T  # [N, 10]
        idx = torch.randperm(d.shape[0], generator=g)[:per]
        feats.append(d[idx])
        maps.append(m[idx])
        source.append(torch.full((len(idx),), len(source), dtype=torch.long))
    db, db_maps = torch.cat(feats), torch.cat(maps)
    h, w = photo.shape[-2:]
    q = appearance_descriptor(photo)[0].flatten(1).T
    nearest = _nearest(db, q)
    out = db_maps[torch.from_numpy(nearest)]
    if info is not None:
        info["source_exemplar"] = torch.cat(source)[torch.from_numpy(nearest)].view(1, 1, h, w)
    t = out.T.reshape(1, 10, h, w)
    return Svbrdf(normalize(t[:, 0:3]), t[:, 3:6], t[:, 6:7], t[:, 7:10])


@register
class LookupMethod(TransferMethod):
    """Nearest-colour lookup (``--method lookup``): instant, a preview and a floor."""

    name = "lookup"

    def run(self, photo, info, timings, allowed=None) -> MethodOutput:
        t = time.perf_counter()
        found: dict = {}
        svbrdf = nearest_colour_lookup(photo, self.exemplars, info=found)
        timings["lookup_s"] = time.perf_counter() - t
        return MethodOutput(svbrdf=svbrdf, source=found.get("source_exemplar"))
