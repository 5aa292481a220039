"""One TransferConfig for every way in: the command line, job files, the API and the
evaluation build the same config, and every result records it in material.json."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from swatch.cli import main
from swatch.cli.transfer import transfer_config_from_cli
from swatch.color import linear_to_srgb
from swatch.errors import ParameterError
from swatch.jobs import TRANSFER_KEYS, JobSpec, job_from_dict, load_jobs, run_jobs
from swatch.materials import save_material
from swatch.methods.patch import PatchConfig
from swatch.outputs import write_image
from swatch.pipeline import STREAM_PIXELS
from swatch.regions import RegionConfig
from swatch.render import render_input
from swatch.synth.procedural import generate
from swatch.train.finetune import FinetuneConfig
from swatch.transfer_config import TransferConfig

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture
def inputs(tmp_path):
    """photo.png (a small render) and ex/ (a material folder)."""
    photo = render_input(generate(3, 48), torch.Generator().manual_seed(0))
    write_image(linear_to_srgb(photo[0]), tmp_path / "photo.png")
    save_material(generate(3, 64), tmp_path / "ex")
    return tmp_path


def _field(config, path: str):
    for part in path.split("."):
        config = getattr(config, part)
    return config


def test_every_job_key_is_a_setting_of_the_config():
    """A job's keys are its files or the names of TransferConfig settings, never both."""
    settings = TransferConfig.settings()
    file_keys = {f.name for f in dataclasses.fields(JobSpec)} - {"config"}
    for key in TRANSFER_KEYS:
        assert key in settings, f"job key {key!r} is no setting of TransferConfig"
        for path in settings[key]:
            _field(TransferConfig(), path)  # each names a real field
        assert key not in file_keys
    assert not file_keys & set(settings)


def test_the_cli_a_job_file_and_the_api_build_the_same_config(inputs):
    options = {
        "method": "net",
        "iterations": 7,
        "seed": 3,
        "tile": 256,
        "overlap": 128,
        "tile_batch": 2,
        "device": "cpu",
        "runtime": "torch",
        "keep_pretrained_normals": "on",
        "normal_convention": "dx",
        "exemplar_scale": 0.5,
        "crop_size": 512,
        "photo_lighting": 0.25,
        "exposure": -1,
        "init": "random",
        "weights": str(inputs / "w.safetensors"),
        "gamma": 2.2,
        "augment": False,
        "do_finetune": False,
    }
    flags = ["--no-augment", "--no-finetune"]
    for key, value in options.items():
        if not isinstance(value, bool):
            flags += ["--" + key.replace("_", "-"), str(value)]
    cli = transfer_config_from_cli(["photo.png", "-e", "ex", "-o", "out", *flags])
    doc = {"photos": "photo.png", "exemplars": ["ex"], "output": "out", **options}
    job = job_from_dict({**doc, "stream_pixels": STREAM_PIXELS}).config
    api = TransferConfig().updated(**options, stream_pixels=STREAM_PIXELS)
    assert cli == job == api
    assert api.patch == PatchConfig(seed=3, exemplar_scale=0.5)
    assert api.finetune == FinetuneConfig(iterations=7, seed=3).updated(
        crop_size=512, exemplar_scale=0.5, photo_lighting=0.25, augment=False
    )
    assert api.exposure == -1.0 and api.weights == options["weights"]
    # The defaults agree too, but for streaming, which only the command line turns on.
    cli = transfer_config_from_cli(["photo.png", "-e", "ex", "-o", "out"])
    assert cli == TransferConfig(stream_pixels=STREAM_PIXELS)
    assert job_from_dict(doc | {"method": "patch"}).config.stream_pixels is None
    auto = transfer_config_from_cli(["p.png", "-e", "ex", "-o", "o", "--exemplar-scale", "auto"])
    assert auto.patch.exemplar_scale is None and auto.finetune.sampling.exemplar_scale == 1.0


def test_a_job_file_sets_lighting_runtime_device_and_streaming(inputs):
    path = inputs / "jobs.toml"
    path.write_text(
        '[[jobs]]\nphotos = ["photo.png"]\nexemplars = ["ex"]\noutput = "out"\n'
        'photo_lighting = 0.5\nruntime = "torch"\ndevice = "cpu"\nstream_pixels = 1000\n'
        "finetune = false\ngamma = 2.2\n"
    )
    (job,) = load_jobs(path)
    c = job.config
    assert c.finetune.lighting.photo_lighting == 0.5 and (c.runtime, c.device) == ("torch", "cpu")
    assert c.stream_pixels == 1000 and c.do_finetune is False and c.gamma == 2.2  # old spelling
    path.write_text(path.read_text() + "tile_batch = 0\n")
    with pytest.raises(Exception, match=r"jobs\[1\]\.tile_batch: must be ≥ 1"):
        load_jobs(path)


def test_a_jobs_seed_reaches_the_patch_method_and_the_fine_tune(inputs):
    doc = {"photos": ["photo.png"], "exemplars": ["ex"], "output": str(inputs / "o"), "seed": 5}
    job = job_from_dict(doc, base=inputs)
    assert job.config.patch.seed == job.config.finetune.seed == 5
    (result,) = run_jobs([job], workers=0)
    assert result.ok, result.error
    meta = json.loads((inputs / "o" / "material.json").read_text())["metadata"]
    assert meta["patch"]["seed"] == 5 and meta["transfer_config"]["finetune"]["seed"] == 5


def test_a_streamed_job_exports_the_material_it_wrote(inputs):
    doc = {
        "photos": ["photo.png"],
        "exemplars": ["ex"],
        "output": "o",
        "stream_pixels": 1000,
        "export": ["gltf"],
    }
    (result,) = run_jobs([job_from_dict(doc, base=inputs)], workers=0)
    assert result.ok, result.error
    meta = json.loads((inputs / "o" / "material.json").read_text())["metadata"]
    assert meta["streamed"] is True and (inputs / "o_export" / "gltf").is_dir()


def test_material_json_holds_the_config_and_rebuilds_it(inputs, capsys):
    out = inputs / "out"
    args = [str(inputs / "photo.png"), "-e", str(inputs / "ex"), "-o", str(out)]
    args += ["--method", "lookup", "--seed", "4", "--exposure", "none"]
    assert main(["transfer", *args]) == 0, capsys.readouterr().err
    saved = json.loads((out / "material.json").read_text())["metadata"]["transfer_config"]
    assert TransferConfig.from_dict(saved) == transfer_config_from_cli(args)


def test_to_dict_is_plain_json_and_from_dict_its_inverse():
    config = TransferConfig(
        method="net", regions=RegionConfig(maps=("roughness",), feather=0.01)
    ).updated(lr=1e-3, scale_range=(0.25, 4.0), patch_size=9, exemplar_scale=None)
    doc = config.to_dict()
    assert json.loads(json.dumps(doc)) == doc
    assert doc["finetune"]["sampling"]["scale_range"] == [0.25, 4.0]
    assert TransferConfig.from_dict(json.loads(json.dumps(doc))) == config
    assert TransferConfig.from_dict({"tile": 768}) == TransferConfig(tile=768)
    with pytest.raises(ParameterError, match="finetune.optim.learning_rate is not a field"):
        TransferConfig.from_dict({"finetune": {"optim": {"learning_rate": 1}}})


def test_updated_takes_fields_sub_settings_and_dotted_paths():
    c = TransferConfig().updated(seed=2, **{"patch.seed": 9}, feather=0.02, **{"optim.lr": 1e-3})
    assert (c.finetune.seed, c.patch.seed, c.regions.feather, c.finetune.optim.lr) == (
        2,
        9,
        0.02,
        1e-3,
    )
    whole = TransferConfig().updated(finetune=FinetuneConfig(iterations=3), iterations=4)
    assert whole.finetune.iterations == 4  # a setting applies on top of the whole group
    with pytest.raises(TypeError, match="no setting 'iteratons'"):
        TransferConfig().updated(iteratons=3)


@pytest.mark.parametrize(
    ("values", "field"),
    [
        ({"tile": 100}, "tile"),
        ({"overlap": 512}, "overlap"),
        ({"tile_batch": 0}, "tile_batch"),
        ({"device": "gpu"}, "device"),
        ({"runtime": "tensorrt"}, "runtime"),
        ({"method": "magic"}, "method"),
        ({"init": "pretrained"}, "init"),
        ({"keep_pretrained_normals": "maybe"}, "keep_pretrained_normals"),
        ({"normal_convention": "yz"}, "normal_convention"),
        ({"exposure": "bright"}, "exposure"),
        ({"exposure": float("nan")}, "exposure"),
        ({"gamma": 0.0}, "gamma"),
        ({"stream_pixels": 0}, "stream_pixels"),
        ({"do_finetune": "yes"}, "do_finetune"),
        ({"patch": FinetuneConfig()}, "patch"),
    ],
)
def test_a_bad_value_names_its_python_field(values, field):
    with pytest.raises(ParameterError) as caught:
        TransferConfig(**values)
    assert caught.value.parameter == field and "--" not in str(caught.value)


def test_the_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TransferConfig().tile = 256  # type: ignore[misc]
