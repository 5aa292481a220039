"""Batches: one fine-tune, one material per photo (pipeline.iter_transfer, transfer_many and
``swatch transfer PHOTO PHOTO ...``)."""

from __future__ import annotations

import json

import pytest
import torch

import swatch
import swatch.methods.net
import swatch.pipeline
import swatch.train.finetune
from swatch.cli import main
from swatch.color import linear_to_srgb
from swatch.materials import save_material
from swatch.outputs import write_image
from swatch.readers import load_material
from swatch.render import render_input
from swatch.synth.procedural import generate
from swatch.train.losses import make_loss

pytestmark = pytest.mark.usefixtures("single_thread", "eager_loss")

FAST = ("--method", "net", "--iterations", "2", "--tile", "256", "--overlap", "128")


@pytest.fixture
def eager_loss(monkeypatch):
    """Fine-tune with the eager loss: compiling it costs far more than these runs."""
    monkeypatch.setattr(swatch.train.finetune, "make_loss", lambda **kw: make_loss())


@pytest.fixture
def finetunes(monkeypatch) -> list[int]:
    """Counts the fine-tunes the pipeline runs (one entry per call)."""
    calls: list[int] = []
    real = swatch.methods.net.finetune

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(swatch.methods.net, "finetune", counted)
    return calls


@pytest.fixture
def photos(tmp_path):
    """Three photos of different sizes, and an exemplar folder."""
    paths = []
    for i, (h, w) in enumerate([(40, 48), (48, 40), (32, 64)]):
        photo = render_input(generate(3 + i, 64), torch.Generator().manual_seed(i))
        paths.append(write_image(linear_to_srgb(photo[0, :, :h, :w]), tmp_path / f"ph{i}.png"))
    return paths, save_material(generate(3, 64), tmp_path / "exemplar")


def test_transfer_many_fine_tunes_once(photos, tiny_weights, finetunes):
    paths, exemplar = photos
    kw = {"method": "net", "weights": tiny_weights(), "tile": 256, "overlap": 128, "iterations": 2}
    out = swatch.transfer_many(paths, [exemplar], **kw)
    assert len(finetunes) == 1
    assert [(m.height, m.width) for m in out] == [(40, 48), (48, 40), (32, 64)]


def test_iter_transfer_records_each_photo_and_the_shared_fine_tune(photos, tiny_weights):
    paths, exemplar = photos
    cfg = swatch.train.finetune.FinetuneConfig().updated(iterations=2)
    results = list(
        swatch.pipeline.iter_transfer(
            paths,
            [exemplar],
            method="net",
            finetune=cfg,
            weights=tiny_weights(),
            tile=256,
            overlap=128,
        )
    )
    assert [r.info["photo_size"] for r in results] == [[48, 40], [40, 48], [64, 32]]
    assert all(r.info["finetune"]["shared_by_photos"] == 3 for r in results)
    assert len({id(r.model) for r in results}) == 1  # the same fine-tuned net for all


def test_each_material_of_a_batch_is_that_photo_s_single_transfer(photos, tiny_weights):
    paths, exemplar = photos
    kw = {"method": "net", "weights": tiny_weights(), "tile": 256, "overlap": 128, "iterations": 2}
    many = swatch.transfer_many(paths, [exemplar], **kw)
    for i in (0, 2):  # the same fine-tune (same seed), so the same maps
        one = swatch.transfer(paths[i], [exemplar], **kw)
        assert torch.equal(one.diffuse, many[i].diffuse) and torch.equal(one.normal, many[i].normal)


def test_cli_batch_writes_one_folder_per_photo(tmp_path, photos, tiny_weights, finetunes, capsys):
    paths, exemplar = photos
    out = tmp_path / "out"
    args = ["transfer", *paths, "-e", exemplar, "-o", out, "--weights", tiny_weights(), *FAST]
    rc = main([str(a) for a in args])
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    assert len(finetunes) == 1
    assert sorted(p.name for p in out.iterdir()) == ["ph0", "ph1", "ph2"]
    for path in paths:
        folder = out / path.stem
        meta = json.loads((folder / "material.json").read_text())["metadata"]
        assert meta["photo"] == str(path) and meta["finetune"]["shared_by_photos"] == 3
        assert load_material(folder).height == {"ph0": 40, "ph1": 48, "ph2": 32}[path.stem]
        assert (folder / "preview.png").is_file()
        assert f"wrote {folder} (" in stdout


def test_cli_batch_checks_every_target_before_fine_tuning(
    tmp_path, photos, tiny_weights, finetunes, capsys
):
    paths, exemplar = photos
    out = tmp_path / "out"
    (out / "ph1").mkdir(parents=True)  # an existing result, no --force
    args = ["transfer", *paths, "-e", exemplar, "-o", out, "--weights", tiny_weights(), *FAST]
    rc = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert rc == 2 and "ph1" in err and "--force" in err, err
    assert finetunes == [] and sorted(p.name for p in out.iterdir()) == ["ph1"]


def test_cli_batch_refuses_photos_with_the_same_stem(tmp_path, photos, tiny_weights, capsys):
    paths, exemplar = photos
    other = tmp_path / "other"
    other.mkdir()
    twin = other / paths[0].name
    twin.write_bytes(paths[0].read_bytes())
    args = ["transfer", paths[0], twin, "-e", exemplar, "-o", tmp_path / "out", *FAST]
    rc = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert rc == 2 and "same file stem 'ph0'" in err, err
    assert not (tmp_path / "out").exists()


def test_a_missing_later_photo_fails_before_fine_tuning(
    tmp_path, photos, tiny_weights, finetunes, capsys
):
    paths, exemplar = photos
    missing = tmp_path / "nope.png"
    args = ["transfer", paths[0], missing, "-e", exemplar, "-o", tmp_path / "out"]
    rc = main([str(a) for a in [*args, "--weights", tiny_weights(), *FAST]])
    err = capsys.readouterr().err
    assert rc == 2 and "nope.png: no such file" in err, err
    assert finetunes == []


def test_save_transfer_writes_the_folder(tmp_path, photos):
    paths, exemplar = photos
    result = swatch.pipeline.run_transfer(paths[0], [exemplar], method="lookup")
    folder = swatch.pipeline.save_transfer(result, tmp_path / "m", metadata={"seed": 7})
    meta = json.loads((folder / "material.json").read_text())["metadata"]
    assert meta["seed"] == 7 and meta["method"] == "lookup"
    with pytest.raises(swatch.ParameterError, match="bits"):
        swatch.pipeline.save_transfer(result, tmp_path / "m2", bits=12)
    assert not (tmp_path / "m2").exists()
    with pytest.raises(swatch.SwatchError, match="already exists"):
        swatch.pipeline.save_transfer(result, folder)
