import pytest
import torch

from swatch.eval.baselines import mean_material
from swatch.eval.metrics import map_rmse
from swatch.methods.lookup import appearance_descriptor, nearest_colour_lookup, reference_render
from swatch.synth.procedural import generate


def test_lookup_recovers_its_own_exemplar_better_than_the_mean(single_thread):
    m = generate(5, size=64)
    photo = reference_render(m)
    out = nearest_colour_lookup(photo, [m])
    assert (out.height, out.width) == (64, 64)
    # the photo is the exemplar's own reference render: most pixels find maps close to theirs
    assert map_rmse(out, m)["diffuse"] < map_rmse(mean_material([m], 64, 64), m)["diffuse"]


def test_descriptor_shape():
    assert appearance_descriptor(torch.rand(1, 3, 9, 11)).shape == (1, 7, 9, 11)


def test_lookup_rejects_bad_inputs():
    m = generate(5, size=16)
    with pytest.raises(ValueError, match="photo"):
        nearest_colour_lookup(torch.rand(3, 16, 16), [m])
    with pytest.raises(ValueError, match="exemplars"):
        nearest_colour_lookup(torch.rand(1, 3, 16, 16), [])
