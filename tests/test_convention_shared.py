"""The normal-convention test on every real normal map in ``../shared/data``.

Each file is read as stored and with its green channel flipped; the convention it is known to
have (``NormalGL``/``nor_gl`` = OpenGL, ``NormalDX`` = DirectX; the vendor-renamed ambientCG
``normal.jpg`` files are OpenGL, measured against their displacement maps) must win both times,
by more than the weak-evidence threshold. ``pytest -s`` prints the table.
"""

from __future__ import annotations

import pytest
import torch

from swatch.convention import ConventionConfig, normal_convention_score
from swatch.images.decode import read_image
from swatch.readers import load_material_with_report

pytestmark = pytest.mark.usefixtures("single_thread")

# Every file `find shared/data -iname '*nor*'` lists, and its known convention.
KNOWN = {
    "ambientcg_via_renderer_rs/Bricks102_1K-JPG/Bricks102_1K-JPG_NormalDX.jpg": "dx",
    "ambientcg_via_renderer_rs/Bricks102_1K-JPG/Bricks102_1K-JPG_NormalGL.jpg": "gl",
    "ambientcg_via_renderer_rs/Ground054_1K-JPG/Ground054_1K-JPG_NormalDX.jpg": "dx",
    "ambientcg_via_renderer_rs/Ground054_1K-JPG/Ground054_1K-JPG_NormalGL.jpg": "gl",
    "ambientcg_via_renderer_rs/Metal049A_1K-JPG/Metal049A_1K-JPG_NormalDX.jpg": "dx",
    "ambientcg_via_renderer_rs/Metal049A_1K-JPG/Metal049A_1K-JPG_NormalGL.jpg": "gl",
    "ambientcg_via_simonwadsack/bark/normal.jpg": "gl",
    "ambientcg_via_simonwadsack/facade/normal.jpg": "gl",
    "ambientcg_via_simonwadsack/metal/normal.jpg": "gl",
    "ambientcg_via_simonwadsack/mossyrock/normal.jpg": "gl",
    "ambientcg_via_simonwadsack/onyx/normal.jpg": "gl",
    "polyhaven_via_edward_h26_personalwebsite/cliff_side/cliff_side_nor_gl_2k.jpg": "gl",
    "polyhaven_via_liminal/interior_concrete_wall_001/interior_concrete_wall_001_nor_gl_1k.jpg": "gl",
    "polyhaven_via_robotlocomotion_models/rosewood_veneer1/rosewood_veneer1_nor_gl_1k.png": "gl",
    "polyhaven_via_wirehouse/metal_plate_02/metal_plate_02_nor_gl_1k.jpg": "gl",
    "polyhaven_via_wirehouse/rusty_metal_05/rusty_metal_05_nor_gl_1k.jpg": "gl",
}


def _verdict(score: float, weak: float) -> str:
    if abs(score) < weak:
        return "weak"
    return "gl" if score > 0 else "dx"


def test_every_listed_normal_map_is_known(shared_data):
    found = {
        str(p.relative_to(shared_data))
        for p in shared_data.rglob("*")
        if p.is_file() and "nor" in p.name.lower()
    }
    assert found == set(KNOWN), sorted(found ^ set(KNOWN))


def test_known_convention_wins_as_stored_and_flipped(shared_data):
    weak = ConventionConfig().weak_below
    rows, wrong = [], []
    for rel, known in KNOWN.items():
        path = shared_data / rel
        if not path.is_file():
            pytest.skip(f"{rel} not in the shared data")
        enc = torch.from_numpy(read_image(path)).permute(2, 0, 1)[None]
        flipped = enc.clone()
        flipped[:, 1] = 1 - flipped[:, 1]
        as_is, flip = (float(s) for s in normal_convention_score(torch.cat([enc, flipped])))
        other = "dx" if known == "gl" else "gl"
        verdicts = (_verdict(as_is, weak), _verdict(flip, weak))
        name = f"{path.parent.name}/{path.name}"
        rows.append(f"{name:<60} {known:<5} {as_is:+.3f}  {flip:+.3f}  {verdicts[0]}/{verdicts[1]}")
        if verdicts != (known, other):
            wrong.append(rows[-1])
    print("\nfile  known  score as stored  score flipped  verdict (stored/flipped)")
    print("\n".join(rows))
    assert not wrong, wrong


def test_folder_loader_detects_unnamed_normals(shared_data):
    """The ambientCG sets renamed to plain ``normal.jpg`` carry no GL/DX token: the loader
    measures them, reports the score and reads them as OpenGL without a warning."""
    folder = shared_data / "ambientcg_via_simonwadsack/bark"
    if not folder.is_dir():
        pytest.skip("bark not in the shared data")
    _, report = load_material_with_report(folder, size=64)
    src = report.map("normal")
    assert src.convention.startswith("OpenGL (detected, score +")
    assert src.convention_score > 0.5
    assert not any("normal" in w for w in report.warnings)
    # Named files are read by their name, and the score is still reported.
    named = shared_data / "ambientcg_via_renderer_rs/Ground054_1K-JPG"
    if named.is_dir():
        _, rep = load_material_with_report(named, size=64)
        assert rep.map("normal").convention.startswith("OpenGL (file name, score +0.99")
