"""Pre-training data: real material folders streamed beside procedural ones."""

import pytest
import torch

from swatch.errors import SwatchError
from swatch.train.pretrain.data import MaterialStream


def test_real_material_folders_are_streamed(tmp_path, config):
    """A material_dirs entry may be one material folder or a folder of them; with
    real_fraction 1 every training sample is a crop of those materials."""
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    save_material(generate(5, size=256), tmp_path / "one")
    (tmp_path / "many").mkdir()
    save_material(generate(6, size=256), tmp_path / "many" / "a")
    save_material(generate(7, size=256), tmp_path / "many" / "b")
    dirs = [str(tmp_path / "one"), str(tmp_path / "many")]
    cfg = config("real", material_dirs=dirs, real_fraction=1.0, roughness_remap=False)
    stream = MaterialStream(cfg)
    assert len(stream.real) == 3
    sample = stream.batch(0)
    assert sample.height == sample.width == cfg.crop_size
    # A crop of a real material, not a procedural draw for this step.
    assert not torch.allclose(sample.diffuse, MaterialStream(config("p")).batch(0).diffuse)
    with pytest.raises(SwatchError, match="not a folder"):
        config("bad", material_dirs=[str(tmp_path / "nope")], real_fraction=0.5)
