"""The pre-training loop: runs, resume, replicas, time limits, devices."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from safetensors.torch import load_file

from swatch.errors import SwatchError
from swatch.train.pretrain.config import PretrainConfig
from swatch.train.pretrain.data import VALIDATION_SEED_BASE, training_seed
from swatch.train.pretrain.loop import learning_rate, pretrain


def test_tiny_run_writes_everything(config):
    cfg = config("a")
    result = pretrain(cfg)
    run = result.run
    for name in (
        "config.yaml",
        "train.csv",
        "val.csv",
        "loss_curve.png",
        "checkpoint.safetensors",
        "weights.safetensors",
        "weights.json",
    ):
        assert (run / name).exists(), name
    assert yaml.safe_load((run / "config.yaml").read_text())["preset"] == "tiny"
    assert len((run / "val.csv").read_text().splitlines()) == 3  # header + steps 2 and 4


def test_resume_is_bit_exact(config):
    straight = pretrain(config("s")).model.state_dict()
    cfg = config("r")
    first = pretrain(cfg, max_steps=2)
    assert first.step == 2
    resumed = pretrain(cfg, resume=True).model.state_dict()
    for k, v in straight.items():
        assert torch.equal(v, resumed[k]), k
    with pytest.raises(SwatchError, match="--resume"):
        pretrain(cfg)  # an existing run is never restarted without a word


def test_seeds_never_reach_validation_range_and_schedule_warms_up():
    cfg = PretrainConfig(seed=123456)
    seeds = {training_seed(cfg, s, r, i) for s in (0, 10**6) for r in (0, 1) for i in range(4)}
    assert all(s < VALIDATION_SEED_BASE for s in seeds) and len(seeds) == 16
    assert learning_rate(cfg, 0) < learning_rate(cfg, cfg.warmup_steps - 1) <= cfg.lr
    assert learning_rate(cfg, cfg.steps) == pytest.approx(cfg.lr_final)


def test_two_gloo_replicas_agree(tmp_path, config):
    cfg = config("ddp", steps=3, val_count=0, checkpoint_every=3)
    cfg_path = tmp_path / "ddp.yaml"
    cfg_path.write_text(cfg.to_yaml())
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node",
        "2",
        "--master_port",
        "29533",
        str(Path(__file__).with_name("ddp_worker.py")),
        str(cfg_path),
        str(tmp_path),
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    a = load_file(str(tmp_path / "rank0.safetensors"))
    b = load_file(str(tmp_path / "rank1.safetensors"))
    init = pretrain(config("init", steps=1, val_count=0), max_steps=0).model.state_dict()
    assert any(not torch.equal(a[k], init[k]) for k in a), "replicas did not train"
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-6), k


def test_stage_two_starts_from_init_weights_and_uses_the_map_weight(tmp_path, config):
    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.net.weights import load_weights, save_weights

    torch.manual_seed(5)
    init = save_weights(SvbrdfUNet(PRESETS["tiny"]), tmp_path / "init.safetensors")
    # lr 0: a run that starts from init_weights must end with exactly those weights.
    frozen = config("two", init_weights=str(init), lr=0.0, lr_final=0.0, steps=2, val_count=0)
    second = pretrain(frozen).model.state_dict()
    start, _ = load_weights(init)
    for k, v in start.state_dict().items():
        assert torch.equal(second[k], v), k
    # A different map weight changes the training signal, hence the weights.
    kw = dict(init_weights=str(init), steps=2, val_count=0)
    a = pretrain(config("mw_a", **kw))
    b = pretrain(config("mw_b", map_weight=5.0, **kw))
    assert any(not torch.equal(a.model.state_dict()[k], v) for k, v in b.model.state_dict().items())


def test_normal_weight_scales_only_the_normal_term(config):
    from swatch.maps import Svbrdf
    from swatch.train.losses import map_loss

    g = torch.Generator().manual_seed(0)

    def material() -> Svbrdf:
        n = torch.nn.functional.normalize(torch.rand(1, 3, 8, 8, generator=g) + 0.5, dim=1)
        return Svbrdf(n, *(torch.rand(1, c, 8, 8, generator=g) for c in (3, 1, 3)))

    a, b = material(), material()
    normal_term = (a.normal - b.normal).abs().mean()
    assert map_loss(a, b, 3.0) - map_loss(a, b) == pytest.approx(float(2 * normal_term), rel=1e-5)
    squared = (a.normal - b.normal).square().mean()
    assert map_loss(a, b, 1.0, 5.0) - map_loss(a, b) == pytest.approx(float(5 * squared), rel=1e-5)
    with pytest.raises(SwatchError, match="normal_weight"):
        config("x", normal_weight=-1.0)
    with pytest.raises(SwatchError, match="normal_l2_weight"):
        config("x", normal_l2_weight=-1.0)


def test_squared_normal_term_pulls_an_ambiguous_relief_to_its_mean():
    """Two equally likely readings ±0.4 of a tilt: L1 prefers committing to one, L2 their mean."""
    from swatch.maps import Svbrdf
    from swatch.train.losses import map_loss

    def tilted(x: float) -> Svbrdf:
        n = torch.nn.functional.normalize(torch.tensor([x, 0.0, 1.0]).view(1, 3, 1, 1), dim=1)
        rest = (torch.full((1, c, 1, 1), 0.5) for c in (3, 1, 3))
        return Svbrdf(n.expand(1, 3, 4, 4), *(r.expand(1, r.shape[1], 4, 4) for r in rest))

    def expected(x: float, l2: float) -> float:
        return sum(float(map_loss(tilted(x), tilted(t), 1.0, l2)) for t in (-0.4, 0.4)) / 2

    assert expected(0.4, 0.0) < expected(0.2, 0.0) < expected(0.0, 0.0)
    assert expected(0.0, 10.0) < expected(0.2, 10.0) < expected(0.4, 10.0)


def test_data_workers_give_the_same_run_as_the_loop(config):
    # Each batch depends only on (seed, step, rank) and the thread count, so building it in
    # workers ahead of the loop changes nothing; a sharing or ordering bug would change weights.
    threads = torch.get_num_threads()
    kw = dict(steps=3, val_count=0, checkpoint_every=3, mix_probability=1.0, threads=1)
    try:
        loop = pretrain(config("loop", **kw)).model.state_dict()
        pool = pretrain(config("pool", data_workers=2, **kw))
    finally:
        torch.set_num_threads(threads)  # the config's threads=1 is process-wide
    for k, v in loop.items():
        assert torch.equal(v, pool.model.state_dict()[k]), k


def test_time_limit_stops_with_a_checkpoint_and_resumes(config):
    cfg = config("t", steps=50, val_count=0, checkpoint_every=25)
    first = pretrain(cfg, max_seconds=0.0)  # past the limit after step 1
    assert first.step == 1
    info = yaml.safe_load((Path(cfg.output_dir) / "checkpoint.json").read_text())
    assert info["step"] == 1
    again = pretrain(cfg, resume=True, max_steps=2)
    assert again.step == 3


@pytest.mark.skipif(
    torch.cuda.is_available(), reason="checks the message on a machine without CUDA"
)
def test_asking_for_cuda_without_a_gpu_is_one_clear_error(config):
    with pytest.raises(SwatchError, match="no CUDA GPU"):
        pretrain(config("c", device="cuda"))


def test_auto_device_trains_on_the_cpu_here(config):
    result = pretrain(config("auto", device="auto", steps=1))
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert next(result.model.parameters()).device.type == want
