"""swatch.shapes: the one tensor shape check and its message."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swatch.errors import ParameterError, SwatchError
from swatch.shapes import check_shape, shape_text


@pytest.mark.parametrize(
    ("shape", "pattern"),
    [
        ((2, 3, 8, 5), "B,3,H,W"),
        ((1, 3, 1, 1), "1,3,H,W"),
        ((4, 2, 1), "B,K,1|3"),
        ((4, 2, 3), "B,K,1|3"),
        ((8, 8, 4), "H,W,1|2|3|4"),
    ],
)
def test_matching_shapes_pass(shape, pattern):
    check_shape(torch.zeros(shape), pattern, name="x")
    check_shape(np.zeros(shape), pattern, name="x")


@pytest.mark.parametrize(
    ("shape", "pattern"),
    [
        ((2, 4, 8, 5), "B,3,H,W"),  # a size
        ((3, 8, 5), "B,3,H,W"),  # too few dimensions
        ((1, 1, 3, 8, 5), "B,3,H,W"),  # too many
        ((2, 3, 8, 5), "1,3,H,W"),  # the batch
        ((4, 2, 2), "B,K,1|3"),  # none of the alternatives
    ],
)
def test_a_mismatch_names_the_parameter_and_both_shapes(shape, pattern):
    with pytest.raises(ParameterError) as e:
        check_shape(torch.zeros(shape), pattern, name="photo")
    assert e.value.parameter == "photo"
    assert str(e.value) == f"photo must have shape {shape_text(pattern)}, got {list(shape)}"
    # Callers that catch the older types still catch it.
    assert isinstance(e.value, SwatchError) and isinstance(e.value, ValueError)


def test_what_is_no_tensor_is_named():
    with pytest.raises(ParameterError, match=r"photo must be a tensor of shape \[B, 3, H, W\]"):
        check_shape([1, 2, 3], "B,3,H,W", name="photo")
    with pytest.raises(ParameterError, match="normal must be a torch.Tensor, got ndarray"):
        check_shape(np.zeros((1, 3, 4, 4)), "B,3,H,W", name="normal", tensor=True)


def test_the_pattern_is_written_as_messages_write_shapes():
    assert shape_text("B,3,H,W") == "[B, 3, H, W]"
    assert shape_text(" B , K , 1|3 ") == "[B, K, 1|3]"
    for bad in ("B,,H", "B,3x,H", "B,-1"):
        with pytest.raises(ValueError, match="shape pattern"):
            shape_text(bad)
