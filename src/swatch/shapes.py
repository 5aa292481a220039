"""Checking a tensor's shape against a pattern such as ``"B,3,H,W"``: the one shape check.

A pattern lists one entry per dimension, separated by commas:

* a number (``3``) is that size exactly;
* numbers joined by ``|`` (``1|3``) are the sizes allowed;
* a name (``B``, ``H``, ``K``) is any size.

A mismatch is a :class:`~swatch.errors.ParameterError` (a :class:`~swatch.errors.SwatchError`
and a :class:`ValueError`) naming the parameter, the shape expected and the shape given::

    >>> check_shape(torch.zeros(1, 4, 8, 8), "B,3,H,W", name="photo")  # doctest: +SKIP
    ParameterError: photo must have shape [B, 3, H, W], got [1, 4, 8, 8]
"""

from __future__ import annotations

import functools

import torch

from swatch.errors import ParameterError


@functools.cache
def _parse(pattern: str) -> tuple[tuple[str, frozenset[int] | None], ...]:
    """``(label, allowed sizes or None for any)`` per dimension of ``pattern``."""
    dims = []
    for part in pattern.split(","):
        label = part.strip()
        if not label:
            raise ValueError(f"empty dimension in shape pattern {pattern!r}")
        if label[0].isdigit():
            try:
                sizes = frozenset(int(s) for s in label.split("|"))
            except ValueError:
                raise ValueError(f"bad dimension {label!r} in shape pattern {pattern!r}") from None
            dims.append((label, sizes))
        elif label.isidentifier():
            dims.append((label, None))
        else:
            raise ValueError(f"bad dimension {label!r} in shape pattern {pattern!r}")
    return tuple(dims)


def shape_text(pattern: str) -> str:
    """``"B,3,H,W"`` as messages write it: ``[B, 3, H, W]``."""
    return "[" + ", ".join(label for label, _ in _parse(pattern)) + "]"


def check_shape(x: object, pattern: str, name: str, *, tensor: bool = False) -> None:
    """Raise :class:`ParameterError` unless ``x`` (a tensor or array) has the shape ``pattern``.

    Args:
        x: anything with a ``shape``: a :class:`torch.Tensor` or a numpy array.
        pattern: one entry per dimension (see the module docstring), e.g. ``"B,3,H,W"``,
            ``"1,3,H,W"``, ``"B,K,1|3"``.
        name: the parameter's name, for the message (``"photo"``, ``"PointLight.position"``).
        tensor: ``x`` must be a :class:`torch.Tensor` (not a numpy array).

    Raises:
        ParameterError: ``x`` has no shape (or is no tensor, with ``tensor``), another number
            of dimensions or a size outside its entry.
    """
    dims = _parse(pattern)
    if tensor and not isinstance(x, torch.Tensor):
        raise ParameterError(name, f"must be a torch.Tensor, got {type(x).__name__}")
    shape = getattr(x, "shape", None)
    if shape is None:
        raise ParameterError(
            name, f"must be a tensor of shape {shape_text(pattern)}, got {type(x).__name__}"
        )
    shape = tuple(int(s) for s in shape)
    if len(shape) != len(dims) or any(
        sizes is not None and s not in sizes for s, (_, sizes) in zip(shape, dims, strict=False)
    ):
        raise ParameterError(name, f"must have shape {shape_text(pattern)}, got {list(shape)}")
