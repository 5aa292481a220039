"""Pre-training configs: bad files and values are one-line errors."""

import pytest

from swatch.errors import SwatchError
from swatch.train.pretrain.config import PretrainConfig


def test_bad_config_is_one_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("scene: sunny\n")
    with pytest.raises(SwatchError, match="scene must be ambient or flash"):
        PretrainConfig.from_yaml(p)
    p.write_text("lerning_rate: 1\n")
    with pytest.raises(SwatchError, match="unknown config keys"):
        PretrainConfig.from_yaml(p)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("device", "tpu", "device must be cpu, cuda or auto"), ("data_workers", -1, "data_workers")],
)
def test_bad_device_settings_are_refused(field, value, message):
    with pytest.raises(SwatchError, match=message):
        PretrainConfig(**{field: value})
