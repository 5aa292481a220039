"""The file-name rules: which map a vendor's file name names."""

from __future__ import annotations

import pytest

from swatch.readers.names import classify, classify_extra


@pytest.mark.parametrize(
    ("name", "role"),
    [
        ("Bricks102_1K-JPG_Color.jpg", "basecolor"),
        ("Bricks102_1K-JPG_NormalGL.jpg", "normal_gl"),
        ("Bricks102_1K-JPG_NormalDX.jpg", "normal_dx"),
        ("Metal049A_1K-JPG_Metalness.jpg", "metallic"),
        ("Bricks102_1K-JPG_AmbientOcclusion.jpg", None),
        ("Bricks102_1K-JPG_Displacement.jpg", None),
        ("Bricks102.png", None),
        ("rusty_metal_05_diff_1k.jpg", "diffuse"),
        ("rusty_metal_05_nor_gl_1k.jpg", "normal_gl"),
        ("metal_plate_02_rough_1k.jpg", "roughness"),
        ("fabric_pattern_07_col_1_1k.jpg", "basecolor"),
        ("cliff_side_arm_2k.jpg", "arm"),
        ("wood_metal_1k.png", "metallic"),
        ("wood_nor_dx_1k.png", "normal_dx"),
        ("wood_disp_1k.png", None),
        ("albedo.jpg", "basecolor"),
        ("Base_Color.png", "basecolor"),
        ("diffuse.png", "diffuse"),
        ("metalness.png", "metallic"),
        ("specular.png", "specular"),
        ("Helmet_metallicRoughness.png", "metal_rough"),
        ("crate_ORM.png", "arm"),
        ("ao.jpg", None),
        ("preview.png", None),
        ("Wall_MaskMap.png", "hdrp_mask"),
        ("Wall_BaseColor.png", "basecolor"),
        ("metal_plate_Roughness.png", "roughness"),
    ],
)
def test_classify(name, role):
    assert classify(name)[0] == role


@pytest.mark.parametrize(
    ("name", "role"),
    [
        ("Bricks102_1K-JPG_AmbientOcclusion.jpg", "ao"),
        ("Wall_Ambient_Occlusion.png", "ao"),
        ("ao.jpg", "ao"),
        ("Bricks102_1K-JPG_Displacement.jpg", "height"),
        ("wood_disp_1k.png", "height"),
        ("Wall_Height.png", "height"),
        ("leaf_Opacity.png", "opacity"),
        ("Bricks102_1K-JPG_Color.jpg", None),
        ("Bricks102.png", None),
        ("ao_preview.png", None),  # the last token wins: a preview render
    ],
)
def test_classify_extra(name, role):
    assert classify_extra(name) == role
