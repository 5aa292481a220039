import pytest
import torch
import torch.nn.functional as F

from swatch.augment import flip, mirror_crop, random_transform, rotate90, scale_crop
from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.scenes import render_point_light


def _bumpy(size: int = 32, seed: int = 0) -> Svbrdf:
    g = torch.Generator().manual_seed(seed)
    m = Svbrdf.constant(1, size, size, diffuse=0.5, specular=0.3, roughness=0.4)
    n = torch.randn(1, 3, size, size, generator=g) * 0.4
    n[:, 2] = 1
    m.normal = F.normalize(n, dim=1)
    m.diffuse = torch.rand(1, 3, size, size, generator=g)
    return m


def _render(m: Svbrdf, light_xyz) -> torch.Tensor:
    light = PointLight(torch.tensor(light_xyz).view(1, 1, 3), torch.full((1, 1, 1), 5.0))
    return render_point_light(m, light)[:, 0]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_rotation_rotates_normals_with_pixels(k):
    m = _bumpy()
    light = torch.tensor([0.7, 0.3, 2.0])
    rot_light = light.clone()
    for _ in range(k):  # CCW quarter turn on screen: (x, y) -> (-y, x)
        rot_light = torch.tensor([-rot_light[1], rot_light[0], rot_light[2]])
    expected = torch.rot90(_render(m, light.tolist()), k, dims=(2, 3))
    got = _render(rotate90(m, k), rot_light.tolist())
    assert torch.allclose(got, expected, atol=1e-5)
    # rotating pixels only (normals untouched) must be visibly wrong: the test can fail
    wrong = m.map(lambda t: torch.rot90(t, k, dims=(2, 3)))
    assert not torch.allclose(_render(wrong, rot_light.tolist()), expected, atol=1e-3)


@pytest.mark.parametrize("horizontal", [True, False])
def test_flip_mirrors_normals(horizontal):
    m = _bumpy()
    light = [0.7, 0.3, 2.0]
    mirrored = [-light[0], light[1], light[2]] if horizontal else [light[0], -light[1], light[2]]
    dim = 3 if horizontal else 2
    expected = torch.flip(_render(m, light), dims=(dim,))
    assert torch.allclose(_render(flip(m, horizontal), mirrored), expected, atol=1e-5)


def test_scale_crop_and_random_transform_shapes_and_determinism():
    m = _bumpy(64)
    out = scale_crop(m, 2.0, 10, 10, 32)
    assert (out.height, out.width) == (32, 32)
    out.validate()
    a = random_transform(m, 32, torch.Generator().manual_seed(3), scale_range=(0.5, 2.0))
    b = random_transform(m, 32, torch.Generator().manual_seed(3), scale_range=(0.5, 2.0))
    c = random_transform(m, 32, torch.Generator().manual_seed(4), scale_range=(0.5, 2.0))
    assert torch.equal(a.diffuse, b.diffuse)
    assert not torch.equal(a.diffuse, c.diffuse)
    a.validate()


def test_mirror_crop_copies_are_the_flipped_material():
    m = _bumpy(16)
    whole = mirror_crop(m, 0, 0, 32)  # 2 × 2 copies: as is, mirrored, mirrored, both
    for (y, x), copy in {
        (0, 0): m,
        (0, 16): flip(m, horizontal=True),
        (16, 0): flip(m, horizontal=False),
        (16, 16): flip(flip(m, horizontal=True), horizontal=False),
    }.items():
        part = whole.crop(y, x, 16, 16)
        for name in ("normal", "diffuse"):
            assert torch.allclose(getattr(part, name), getattr(copy, name)), (y, x, name)


def test_scales_below_what_fits_zoom_out_unless_nothing_may_be_mirrored():
    m = _bumpy(32)
    out = random_transform(m, 32, torch.Generator().manual_seed(0), scale_range=(0.5, 0.5))
    small = m.resize(16, 16)
    assert (out.height, out.width) == (32, 32)
    out.validate()
    # The shrunk material, mirrored and turned: its mean colour, not a crop of the original.
    assert torch.allclose(out.diffuse.mean((2, 3)), small.diffuse.mean((2, 3)), atol=1e-5)
    kept = random_transform(m, 32, torch.Generator().manual_seed(0), (0.5, 0.5), rotate=False)
    assert torch.equal(kept.diffuse, m.diffuse)  # one exemplar: raised to what fits, a crop
