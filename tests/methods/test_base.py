import inspect

import pytest

import swatch.pipeline as pipeline
from swatch.errors import ParameterError
from swatch.methods import DEFAULT_METHOD, METHODS, TransferMethod, method_class
from swatch.transfer_config import TransferConfig


def test_every_method_is_registered_under_its_name_and_patch_is_the_default():
    assert DEFAULT_METHOD == "patch" and METHODS[0] == "patch"
    for name in METHODS:
        cls = method_class(name)
        assert issubclass(cls, TransferMethod) and cls.name == name
    assert method_class("patch").streams and method_class("patch").constrains_regions
    assert method_class("net").streams and not method_class("lookup").streams


def test_an_unknown_method_is_a_parameter_error_naming_the_choices():
    with pytest.raises(ParameterError, match="method must be patch, lookup or net"):
        method_class("tiles")


def test_the_pipeline_reaches_methods_only_through_the_registry():
    """No branch on a method's name in the pipeline: what differs lives in the method."""
    source = inspect.getsource(pipeline)
    for name in METHODS:
        assert f'method == "{name}"' not in source and f'method != "{name}"' not in source
    assert "patch_transfer" not in source and "nearest_colour_lookup" not in source
    assert TransferConfig().method == "patch"
