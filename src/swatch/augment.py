"""Geometric augmentation of SVBRDFs that keeps them physically consistent.

Rotating or mirroring a material's pixels is not enough: its normal *vectors* must rotate and
mirror with them, or the augmented material lights from the wrong side. Every function here is
exact for the renderer's OpenGL frame (x right, y up): rendering a transformed material under a
transformed light equals transforming the render (tests/test_augment.py).
"""

from __future__ import annotations

import torch

from swatch.maps import Svbrdf


def rotate90(svbrdf: Svbrdf, k: int) -> Svbrdf:
    """Rotate the material by k·90° counter-clockwise (as displayed), vectors included.

    On screen (y up) a CCW quarter turn maps (x, y) → (−y, x).
    """
    k = k % 4
    if k == 0:
        return svbrdf
    out = svbrdf.map(lambda t: torch.rot90(t, k, dims=(2, 3)))
    n = out.normal
    nx, ny, nz = n[:, 0:1], n[:, 1:2], n[:, 2:3]
    for _ in range(k):
        nx, ny = -ny, nx
    out.normal = torch.cat([nx, ny, nz], 1)
    return out


def flip(svbrdf: Svbrdf, horizontal: bool = True) -> Svbrdf:
    """Mirror left↔right (n_x → −n_x) or top↔bottom (n_y → −n_y)."""
    dim = 3 if horizontal else 2
    out = svbrdf.map(lambda t: torch.flip(t, dims=(dim,)))
    sign = torch.tensor(
        [-1.0, 1.0, 1.0] if horizontal else [1.0, -1.0, 1.0], dtype=out.dtype, device=out.device
    )
    out.normal = out.normal * sign.view(1, 3, 1, 1)
    return out


def scale_crop(svbrdf: Svbrdf, scale: float, top: int, left: int, size: int) -> Svbrdf:
    """Crop a ``size/scale`` window at (top, left) and resample it to ``size`` (scale > 1 zooms in)."""
    src = max(1, round(size / scale))
    src = min(src, svbrdf.height, svbrdf.width)
    top = min(max(0, top), svbrdf.height - src)
    left = min(max(0, left), svbrdf.width - src)
    return svbrdf.crop(top, left, src, src).resize(size, size)


def mirror_crop(svbrdf: Svbrdf, top: int, left: int, size: int) -> Svbrdf:
    """A ``size × size`` window at (top, left) of the material mirrored without end.

    Each copy is the material mirrored left↔right and/or top↔bottom with its normals
    (n_x → −n_x, n_y → −n_y, as :func:`flip`), so the fill is continuous and lights
    consistently; (top, left) may lie anywhere in ``[0, 2·height) × [0, 2·width)``.
    """

    def axis(n: int, offset: int) -> tuple[torch.Tensor, torch.Tensor]:
        k = (offset + torch.arange(size)) % (2 * n)
        mirrored = k >= n
        return torch.where(mirrored, 2 * n - 1 - k, k), mirrored

    rows, my = axis(svbrdf.height, top)
    cols, mx = axis(svbrdf.width, left)
    out = svbrdf.map(lambda t: t[:, :, rows][:, :, :, cols])
    n = out.normal
    sx = torch.where(mx, -1.0, 1.0).to(n).view(1, 1, 1, -1)
    sy = torch.where(my, -1.0, 1.0).to(n).view(1, 1, -1, 1)
    out.normal = torch.cat([n[:, 0:1] * sx, n[:, 1:2] * sy, n[:, 2:3]], 1)
    return out


def random_transform(
    svbrdf: Svbrdf,
    size: int,
    generator: torch.Generator,
    scale_range: tuple[float, float] = (1.0, 1.0),
    rotate: bool = True,
) -> Svbrdf:
    """Random log-uniform scale, crop, 90° rotation and flip of a batch-1 material.

    A scale whose window would not fit inside the material (zooming out past it: any scale
    below 1 for an exemplar the size of the crop) shrinks the whole material by it and fills
    the crop with its mirror images (:func:`mirror_crop`) at a random offset. Without
    ``rotate`` (one exemplar: scaling and cropping only, paper §3.4) nothing is mirrored and
    such a scale is raised to what fits.
    """
    lo, hi = scale_range
    u = float(torch.rand((), generator=generator))
    scale = float(torch.exp(torch.tensor(lo).log() * (1 - u) + torch.tensor(hi).log() * u))
    fit = size / min(svbrdf.height, svbrdf.width)
    if rotate and scale < fit:
        h, w = (max(2, round(n * scale)) for n in (svbrdf.height, svbrdf.width))
        top = int(torch.randint(0, 2 * h, (), generator=generator))
        left = int(torch.randint(0, 2 * w, (), generator=generator))
        out = mirror_crop(svbrdf.resize(h, w), top, left, size)
    else:
        scale = max(scale, fit)
        src = min(max(1, round(size / scale)), svbrdf.height, svbrdf.width)
        top = int(torch.randint(0, svbrdf.height - src + 1, (), generator=generator))
        left = int(torch.randint(0, svbrdf.width - src + 1, (), generator=generator))
        out = scale_crop(svbrdf, size / src, top, left, size)
    if rotate:
        out = rotate90(out, int(torch.randint(0, 4, (), generator=generator)))
        if bool(torch.rand((), generator=generator) < 0.5):
            out = flip(out, horizontal=True)
    return out


def exemplar_sample(
    exemplars: list[Svbrdf],
    size: int,
    generator: torch.Generator,
    augment: bool = True,
    scale_range: tuple[float, float] = (0.5, 2.0),
    rotate: bool = True,
    single_probability: float = 0.1,
) -> Svbrdf:
    """One fine-tuning target (paper §3.4): a random pair of exemplars, each randomly scaled,
    cropped, rotated and flipped, composed through a thresholded low-frequency Perlin mask.

    With one exemplar only scale and crop are applied (paper §3.4: "when only one exemplar is
    provided, we only augment it with scaling and cropping"); with probability
    ``single_probability`` of K ≥ 2 one transformed exemplar is used without a mask. With
    ``augment=False`` (the paper's ablation) it is a plain random crop of one exemplar.
    """
    from swatch.synth.mixing import perlin_mask

    k = len(exemplars)
    if not augment:
        src = exemplars[int(torch.randint(k, (), generator=generator))]
        return random_transform(src, size, generator, scale_range=(1.0, 1.0), rotate=False)
    if k == 1:
        return random_transform(exemplars[0], size, generator, scale_range, rotate=False)
    i = int(torch.randint(k, (), generator=generator))
    a = random_transform(exemplars[i], size, generator, scale_range, rotate)
    if float(torch.rand((), generator=generator)) < single_probability:
        return a
    j = int(torch.randint(k - 1, (), generator=generator))
    j = j + 1 if j >= i else j
    b = random_transform(exemplars[j], size, generator, scale_range, rotate)
    mask = perlin_mask(size, size, generator)
    return _switch(a, b, mask)


def _switch(a: Svbrdf, b: Svbrdf, mask: torch.Tensor) -> Svbrdf:
    """Hard per-pixel choice between two materials (the mask is binary)."""
    return Svbrdf(**{n: torch.where(mask > 0.5, ta, getattr(b, n)) for n, ta in a.items()})
