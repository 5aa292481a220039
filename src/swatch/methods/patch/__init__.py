"""Patch-based image analogy: the default transfer method (``--method patch``).

After Hertzmann et al., "Image Analogies" (SIGGRAPH 2001) and Melendez et al., "Relightable
Buildings from Images" (2012): the exemplars are pairs (appearance, maps). Their appearance is
rendered under the photo's light; every photo neighbourhood is matched to the exemplar
neighbourhood that looks most alike, and the maps of the matched neighbourhoods are pasted and
averaged.

1. **Light** (:mod:`~swatch.methods.patch.light`). ``lights="fit"`` fits one point light, a
   uniform fill, an exposure, a gradient across the photo and the light's colour to the photo's
   low-frequency shading, renders every exemplar under the light and fill as if it lay at a grid
   of places on the photo's plane, and divides the gradient and colour out of the photo; ``lights="guess"`` renders every exemplar as a whole
   plane under a frontal light and a ring of input-scene point lights.
2. **Scale.** Each exemplar is resampled to the photo's pixel scale: by ``exemplar_scale``, or
   by the scale whose neighbourhoods most photo pixels match (:class:`PatchMatcher`).
3. **Features** (:mod:`~swatch.methods.patch.library`). ``patch_size²`` neighbourhoods of the
   log image, Gaussian-weighted, with their mean luminance removed (what is left — texture and
   chroma — does not change with exposure or with smooth shading), reduced by PCA; plus the
   removed level relative to the exposure, and in ``fit`` mode the place on the plane.
4. **Matching** (:mod:`~swatch.methods.patch.kernels`). Approximate nearest neighbours in a
   FAISS inverted-file index for every ``query_stride``-th pixel, then scan-order PatchMatch
   propagation: a pixel also tries its neighbours' matches shifted by one pixel, preferred by a
   coherence factor, so texture comes across whole.
5. **Voting.** Every output pixel averages the maps that all the matched neighbourhoods that
   cover it propose (Gaussian weights), then normals are renormalised.
6. **Shrinkage** (:mod:`~swatch.methods.patch.shrinkage`). Copied normals (their tilt),
   roughness and specular are pulled towards their exemplar's mean by how little they predict
   a held-out part of it.

The photo is matched band by band (:mod:`~swatch.methods.patch.engine`), so memory stays flat
whatever its size. Everything is seeded: the same inputs and :class:`PatchConfig` give the same
maps.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from swatch.maps import Svbrdf
from swatch.methods.patch.config import AUTO_SCALES, PatchConfig
from swatch.methods.patch.engine import PatchMatcher
from swatch.methods.patch.light import FittedLight, fit_light
from swatch.shapes import check_shape

__all__ = [
    "AUTO_SCALES",
    "FittedLight",
    "PatchConfig",
    "PatchMatcher",
    "fit_light",
    "match_features",
    "patch_transfer",
]


def _check_inputs(photo, exemplars: list[Svbrdf]) -> None:
    check_shape(photo, "1,3,H,W", name="photo", tensor=True)
    if not exemplars:
        raise ValueError("exemplars must hold at least one material")
    for i, e in enumerate(exemplars):
        if e.batch != 1:
            raise ValueError(f"exemplars[{i}] has batch {e.batch}; pass batch-1 materials")


def _matcher(photo: torch.Tensor, exemplars: list[Svbrdf], cfg: PatchConfig, allowed=None):
    _check_inputs(photo, exemplars)
    photo = photo.float().cpu().clamp(0, 1)
    exemplars = [e.to("cpu", torch.float32) for e in exemplars]

    def rows(index: np.ndarray) -> torch.Tensor:
        return photo[:, :, torch.from_numpy(index)]

    return PatchMatcher(exemplars, rows, tuple(photo.shape[-2:]), cfg, allowed)


@torch.no_grad()
def match_features(
    photo: torch.Tensor, exemplars: list[Svbrdf], config: PatchConfig | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The vectors :func:`patch_transfer` matches: ``(library [N, D'], photo [H·W, D'])``.

    For measuring nearest-neighbour libraries on real data (``benchmarks/bench_patch.py``).
    """
    m = _matcher(photo, exemplars, config or PatchConfig())
    h, w = photo.shape[-2:]
    q = m.queries(m.features(0, h), np.arange(h), np.arange(w), m.place(0))
    return torch.from_numpy(m.lib.features), torch.from_numpy(q)


@torch.no_grad()
def patch_transfer(
    photo: torch.Tensor,
    exemplars: list[Svbrdf],
    config: PatchConfig | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    info: dict | None = None,
    allowed: torch.Tensor | None = None,
) -> Svbrdf:
    """Transfer the exemplars' maps onto the photo by patch-based image analogy.

    Args:
        photo: linear ``[1, 3, H, W]`` photo in [0, 1].
        exemplars: batch-1 materials, each at least ``patch_size`` pixels on a side.
        config: :class:`PatchConfig` (defaults when ``None``).
        on_progress: called with ``(done, total)`` bands as matching proceeds.
        info: if given, filled with what was found (fitted light, exemplar scales, index,
            library size, seconds per stage) and ``source_exemplar``, the ``[1, 1, H, W]``
            index of the exemplar each pixel's match came from (a tensor, not JSON).
        allowed: ``[H, W]`` integer exemplar each pixel may copy from (−1: any), or ``None``.

    Returns:
        The photo-sized :class:`~swatch.maps.Svbrdf`.

    Raises:
        ValueError: on a bad ``photo`` shape, no or too small ``exemplars``, or a bad
            ``config`` field (named).

    Example:
        >>> from swatch.synth.procedural import generate
        >>> from swatch.render.scenes import render_input
        >>> m = generate(0, size=48)
        >>> out = patch_transfer(render_input(m, None, augment=False), [m])
        >>> (out.height, out.width)
        (48, 48)
    """
    cfg = config or PatchConfig()
    if allowed is not None:
        allowed = np.ascontiguousarray(torch.as_tensor(allowed).numpy().astype(np.int8))
    m = _matcher(photo, exemplars, cfg, allowed)
    maps, sources = [], []
    for _, block, source, _ in m.bands(on_progress):
        maps.append(block)
        sources.append(source)
    t = torch.from_numpy(np.concatenate(maps, 1)).unsqueeze(0)
    if info is not None:
        info.update(m.info())
        info["source_exemplar"] = torch.from_numpy(np.concatenate(sources).astype(np.int64))[
            None, None
        ]
    return Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])
