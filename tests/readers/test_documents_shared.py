"""A real material from ``../shared/data`` as a ``.zip``, a ``.glb`` and a ``.usdz`` works as an
exemplar (``swatch transfer -e``): the maps the exemplar loader reads equal the folder's."""

from __future__ import annotations

import zipfile

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.export import export_material
from swatch.maps import Svbrdf
from swatch.readers import load_exemplars, load_material

pytestmark = pytest.mark.usefixtures("single_thread")

FOLDER = "ambientcg_via_renderer_rs/Bricks102_1K-JPG"
SIZE = 256
STEP = 1.01 / 255  # one 8-bit step
LINEAR_STEP = 0.51 / 255


@pytest.fixture
def bricks(shared_data):
    folder = shared_data / FOLDER
    if not folder.is_dir():
        pytest.skip(
            f"{FOLDER} not in the shared data — put the sample materials at ../shared/data "
            "beside the repository (or set SWATCH_TEST_DATA)"
        )
    return folder


def _srgb_gap(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(torch.quantile((linear_to_srgb(a) - linear_to_srgb(b)).abs().flatten(), 0.999))


def _assert_same_maps(got: Svbrdf, want: Svbrdf, where: str) -> None:
    assert (got.height, got.width) == (want.height, want.width), where
    assert float((got.normal * want.normal).sum(1).min()) > 0.9995, where  # within ~1.8°
    assert float((got.roughness - want.roughness).abs().max()) <= LINEAR_STEP, where
    assert _srgb_gap(got.diffuse, want.diffuse) <= STEP, where
    assert _srgb_gap(got.specular, want.specular) <= STEP, where


def test_a_zip_of_the_folder_reads_as_the_folder(tmp_path, bricks):
    archive = tmp_path / f"{bricks.name}.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in sorted(bricks.iterdir()):
            if f.suffix.lower() == ".jpg":
                z.write(f, f"{bricks.name}/{f.name}")  # a folder inside, as vendors ship them
    (got,) = load_exemplars(archive, size=SIZE)
    want = load_material(bricks, size=SIZE)
    for name, t in want.items():
        assert torch.equal(getattr(got, name), t), f"zip: {name}"


@pytest.mark.parametrize(("fmt", "suffix"), [("gltf", ".glb"), ("usdz", ".usdz")])
def test_exports_read_back_as_exemplars(tmp_path, bricks, fmt, suffix):
    want = load_material(bricks, size=SIZE)
    out = export_material(want, tmp_path / f"bricks{suffix}", fmt, name="bricks")
    (got,) = load_exemplars(out, size=SIZE)
    _assert_same_maps(got, want, f"{fmt}: {out.name}")
