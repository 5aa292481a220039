"""Test-time augmentation (swatch.tta): exact equivariance and the inverse maps of normals."""

import pytest
import torch

from swatch.augment import flip, rotate90
from swatch.errors import SwatchError
from swatch.maps import Svbrdf, normalize
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.tta import dihedral_predict, dihedral_transforms


def gradient_predictor(image: torch.Tensor) -> Svbrdf:
    """An exactly equivariant 'network': channel 0 is a height field, normals from its
    central differences (periodic), albedo and roughness pointwise. In the renderer's frame
    (x right, y up) n ∝ (−∂h/∂x, −∂h/∂y, 1) and y runs against the row index."""
    h = image[:, 0:1]
    dx = (torch.roll(h, -1, 3) - torch.roll(h, 1, 3)) / 2
    d_row = (torch.roll(h, -1, 2) - torch.roll(h, 1, 2)) / 2
    normal = normalize(torch.cat([-dx, d_row, torch.ones_like(h)], 1))
    colour = (image + 1) / 2
    return Svbrdf(normal, colour, colour[:, 1:2], colour.flip(1))


def _channels(s: Svbrdf) -> torch.Tensor:
    return torch.cat([s.normal, s.diffuse, s.roughness, s.specular], 1)


@pytest.mark.parametrize("count", [2, 4, 8])
def test_an_equivariant_predictor_is_unchanged(count):
    """If the normal vectors were mapped back with the wrong sign or turn, averaging the copies
    of an exactly equivariant predictor would flatten or twist its normals."""
    image = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0)) * 2 - 1
    plain = _channels(gradient_predictor(image))
    averaged = _channels(dihedral_predict(gradient_predictor, count)(image))
    assert torch.allclose(averaged, plain, atol=1e-5)


def test_full_group_average_is_exactly_equivariant():
    """Averaging over all of D4 makes any network equivariant: predicting a rotated, mirrored
    photo gives the rotated, mirrored maps."""
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    image = torch.rand(1, 3, 256, 256, generator=torch.Generator().manual_seed(1)) * 2 - 1
    predict = dihedral_predict(net.predict, 8)
    with torch.no_grad():
        base = predict(image)
        moved = predict(torch.flip(torch.rot90(image, 1, dims=(2, 3)), dims=(3,)))
        plain = net.predict(image)
    expected = flip(rotate90(base, 1), horizontal=True)
    assert torch.allclose(_channels(moved), _channels(expected), atol=1e-5)
    # ...which a single pass of a random network is not.
    assert (_channels(plain) - _channels(base)).abs().max() > 1e-3


def test_one_copy_is_the_plain_predictor():
    assert dihedral_predict(gradient_predictor, 1) is gradient_predictor
    assert dihedral_transforms(8) == [(k, m) for m in (False, True) for k in range(4)]
    assert len(set(dihedral_transforms(4))) == 4 and len(set(dihedral_transforms(2))) == 2


@pytest.mark.parametrize("count", [0, 3, 16])
def test_bad_counts_are_refused(count):
    with pytest.raises(SwatchError, match="--tta must be one of 1, 2, 4, 8"):
        dihedral_transforms(count)


def test_rotations_need_square_tiles():
    with pytest.raises(ValueError, match="square"):
        dihedral_predict(gradient_predictor, 4)(torch.zeros(1, 3, 16, 32))
    out = dihedral_predict(gradient_predictor, 2)(torch.zeros(1, 3, 16, 32))
    assert out.diffuse.shape == (1, 3, 16, 32)
