"""Fine-tuning (swatch.train.finetune): the grouped settings, their validation, the gradient and
divergence guards."""

import dataclasses
import json
import math

import pytest
import torch

from swatch.errors import ParameterError
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.synth import generate
from swatch.train.finetune import (
    FinetuneConfig,
    FinetuneHistory,
    GuardConfig,
    LossConfig,
    OptimConfig,
    SamplingConfig,
    _DivergenceGuard,
    _finite_gradients,
    finetune,
)


def test_settings_are_grouped_and_saved_as_nested_json():
    doc = json.loads(json.dumps(FinetuneConfig().to_dict()))
    assert set(doc) == {"iterations", "seed", "optim", "sampling", "lighting", "loss", "guard"}
    assert doc["optim"] == {"lr": 3e-4, "beta1": 0.5}
    assert doc["sampling"]["scale_range"] == [0.5, 2.0] and doc["sampling"]["augment"] is True
    assert set(doc["loss"]) == {
        "map_weight",
        "n_diffuse",
        "n_specular",
        "ssim_views",
        "compile_render",
    }
    assert set(doc["guard"]) == {
        "collapse_factor",
        "collapse_patience",
        "snapshot_every",
        "plateau_factor",
        "plateau_patience",
        "saturation_share",
    }


def test_updated_takes_names_and_dotted_paths_and_leaves_the_original_alone():
    base = FinetuneConfig()
    cfg = base.updated(iterations=7, lr=1e-3, augment=False, **{"loss.map_weight": 0.1})
    assert (cfg.iterations, cfg.optim.lr, cfg.sampling.augment, cfg.loss.map_weight) == (
        7,
        1e-3,
        False,
        0.1,
    )
    assert cfg.optim.beta1 == base.optim.beta1 and cfg.guard == base.guard
    assert base == FinetuneConfig()
    # A JSON list (variant runners) becomes the tuple the field holds.
    assert base.updated(scale_range=[0.8, 1.25]).sampling.scale_range == (0.8, 1.25)
    with pytest.raises(TypeError, match="no setting 'lr_final_ratio'"):
        base.updated(lr_final_ratio=0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.optim.lr = 1.0  # validated once, so never changed afterwards


def test_setting_names_are_unique_across_the_groups():
    settings = FinetuneConfig.settings()
    leaves = [p.rpartition(".")[2] for p in set(settings.values())]
    assert len(leaves) == len(set(leaves))
    assert settings["lr"] == settings["optim.lr"] == "optim.lr"
    assert settings["iterations"] == "iterations"


BAD_SETTINGS = [
    (FinetuneConfig, {"iterations": -1}, "iterations", "iterations must be ≥ 0, got -1"),
    (FinetuneConfig, {"seed": 1.5}, "seed", "whole number"),
    (FinetuneConfig, {"optim": {"lr": 1e-3}}, "optim", "must be an instance of OptimConfig"),
    (OptimConfig, {"lr": 0.0}, "lr", "positive finite"),
    (OptimConfig, {"lr": math.nan}, "lr", "positive finite"),
    (OptimConfig, {"beta1": 1.0}, "beta1", "[0, 1)"),
    (SamplingConfig, {"crop_size": 300}, "crop_size", "multiple of 256"),
    (SamplingConfig, {"crop_size": 0}, "crop_size", "multiple of 256"),
    (SamplingConfig, {"scale_range": (2.0, 0.5)}, "scale_range", "low ≤ high"),
    (SamplingConfig, {"scale_range": (0.5,)}, "scale_range", "two finite numbers"),
    (SamplingConfig, {"exemplar_scale": 0.0}, "exemplar_scale", "positive finite"),
    (SamplingConfig, {"exemplar_scale": math.inf}, "exemplar_scale", "positive finite"),
    (SamplingConfig, {"single_probability": 1.5}, "single_probability", "[0, 1]"),
    (LossConfig, {"map_weight": -1.0}, "map_weight", "≥ 0"),
    (LossConfig, {"n_specular": -1}, "n_specular", "≥ 0"),
    (LossConfig, {"n_diffuse": 0, "n_specular": 0}, "n_diffuse", "at least 1"),
    (LossConfig, {"ssim_views": 1.5}, "ssim_views", "whole number"),
    (GuardConfig, {"collapse_factor": -1.0}, "collapse_factor", "≥ 0"),
    (GuardConfig, {"collapse_patience": 0}, "collapse_patience", "≥ 1"),
    (GuardConfig, {"snapshot_every": 0}, "snapshot_every", "≥ 1"),
    (GuardConfig, {"plateau_factor": 1.0}, "plateau_factor", "> 1"),
    (GuardConfig, {"plateau_patience": 0}, "plateau_patience", "≥ 1"),
    (GuardConfig, {"saturation_share": 1.5}, "saturation_share", "[0, 1]"),
]


@pytest.mark.parametrize(("cls", "kwargs", "parameter", "says"), BAD_SETTINGS)
def test_bad_settings_are_refused_when_built_naming_the_python_parameter(
    cls, kwargs, parameter, says
):
    with pytest.raises(ParameterError) as caught:
        cls(**kwargs)
    e = caught.value
    assert isinstance(e, ValueError) and e.parameter == parameter
    assert str(e).startswith(f"{parameter} ") and says in str(e), str(e)
    assert "--" not in str(e), str(e)  # flags are the CLI's business


def test_updated_validates_too():
    with pytest.raises(ParameterError, match="^exemplar_scale must be a positive finite number"):
        FinetuneConfig().updated(exemplar_scale=0.0)


def test_zero_iterations_leave_the_network_alone():
    torch.manual_seed(0)
    model = SvbrdfUNet(NetConfig(ngf=4))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    history = finetune(model, [generate(1, 64)], FinetuneConfig(iterations=0))
    assert history.losses == [] and all(
        torch.equal(before[k], v) for k, v in model.state_dict().items()
    )


def test_the_same_seed_gives_the_same_weights_and_another_seed_others():
    runs = {}
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        torch.manual_seed(0)
        model = SvbrdfUNet(NetConfig(ngf=4))
        finetune(model, [generate(1, 64), generate(2, 64)], FinetuneConfig(iterations=2, seed=seed))
        runs[name] = model.state_dict()
    assert all(torch.equal(runs["a"][k], runs["b"][k]) for k in runs["a"])
    assert any(not torch.equal(runs["a"][k], runs["c"][k]) for k in runs["a"])


def _optimiser_with_grads(*grads: list[float]) -> torch.optim.Optimizer:
    params = [torch.nn.Parameter(torch.zeros(len(g))) for g in grads]
    for p, g in zip(params, grads, strict=True):
        p.grad = torch.tensor(g)
    return torch.optim.Adam(params)


def test_gradient_guard_leaves_finite_steps_alone_and_skips_non_finite_ones():
    history = FinetuneHistory()
    opt = _optimiser_with_grads([300.0, 400.0], [0.0])
    assert _finite_gradients(opt, history)
    assert opt.param_groups[0]["params"][0].grad.tolist() == [300.0, 400.0]  # bit for bit
    assert history.skipped_steps == 0
    for bad in (math.inf, math.nan):
        opt = _optimiser_with_grads([1.0, bad], [0.0])
        assert not _finite_gradients(opt, history)
        assert all(p.grad is None for p in opt.param_groups[0]["params"])
    assert history.skipped_steps == 2


def test_divergence_guard_restores_the_last_healthy_snapshot_after_a_collapse():
    model = torch.nn.Linear(2, 2)
    opt = torch.optim.Adam(model.parameters())
    guard = _DivergenceGuard(GuardConfig(), model, opt)
    for step in range(1, 61):
        with torch.no_grad():
            model.weight.add_(1.0)  # the weights move every step
        assert not guard.after_step(step, 0.5 + 0.01 * (step % 3))
        if step == 50:
            at_snapshot = model.weight.detach().clone()
    # One spike is not a collapse.
    assert not guard.after_step(61, 7.0) and not guard.after_step(62, 0.5)
    with torch.no_grad():
        model.weight.mul_(100.0)  # the net blows up ...
    assert not guard.after_step(63, 9.0) and not guard.after_step(64, 9.0)
    assert guard.after_step(65, 9.0)  # ... and stays dead for collapse_patience steps
    torch.testing.assert_close(model.weight, at_snapshot)
    assert guard.lr_scale == 0.5


def _healthy_guard(cfg: GuardConfig, steps: int = 60) -> tuple[_DivergenceGuard, torch.nn.Module]:
    """A guard after ``steps`` healthy steps (loss ≈ 2.2) whose weights moved every step."""
    model = torch.nn.Linear(2, 2)
    guard = _DivergenceGuard(cfg, model, torch.optim.Adam(model.parameters()))
    for step in range(1, steps + 1):
        with torch.no_grad():
            model.weight.add_(1.0)
        assert not guard.after_step(step, 2.2 + 0.1 * (step % 3), saturated=0.01)
    return guard, model


def test_divergence_guard_catches_a_plateau_below_the_spike_factor():
    # A fine-tune at too high a rate: the loss jumps from ≈ 2.2 to 9 (4× — under the spike
    # factor 5) and stays there, every output saturated.
    guard, model = _healthy_guard(GuardConfig(saturation_share=0))
    at_snapshot = model.weight.detach() - 10.0  # the weights of step 50
    with torch.no_grad():
        model.weight.mul_(100.0)
    step = 61
    while not guard.after_step(step, 9.0):
        step += 1
    assert step - 61 == GuardConfig().plateau_patience - 1  # the 10th step at 4×
    torch.testing.assert_close(model.weight, at_snapshot)
    assert guard.lr_scale == 0.5
    # The spike test alone (the guard as it was) never fires on it.
    guard, _ = _healthy_guard(GuardConfig(plateau_factor=0, saturation_share=0))
    assert not any(guard.after_step(step, 9.0) for step in range(61, 200))


def test_divergence_guard_catches_saturated_outputs_whatever_the_loss():
    guard, _ = _healthy_guard(GuardConfig())
    assert not guard.after_step(61, 2.2, saturated=0.99)
    assert not guard.after_step(62, 2.2, saturated=0.99)
    assert guard.after_step(63, 2.2, saturated=0.99)
    assert guard.lr_scale == 0.5


def test_divergence_guard_restores_a_snapshot_only_once_healthy_steps_followed_it():
    # The collapse begins 3 steps after the step-50 snapshot: that one is suspect, so the
    # rollback goes back to step 0's state.
    model = torch.nn.Linear(2, 2)
    start = model.weight.detach().clone()
    guard = _DivergenceGuard(GuardConfig(), model, torch.optim.Adam(model.parameters()))
    for step in range(1, 54):
        with torch.no_grad():
            model.weight.add_(1.0)
        assert not guard.after_step(step, 2.2 + 0.1 * (step % 3))
    assert [guard.after_step(step, 30.0) for step in (54, 55, 56)] == [False, False, True]
    torch.testing.assert_close(model.weight, start)


def test_finetune_rolls_back_a_planted_plateau_and_lowers_the_rate(monkeypatch):
    import swatch.train.finetune as ft

    lrs = []

    def plateau_step(model, opt, loss_fn, exemplars, cfg, generator, history):
        lr = opt.param_groups[0]["lr"]
        lrs.append(lr)
        # Healthy at first; from step 40 the loss sits at 4× with every output saturated,
        # until the rate is lowered.
        if len(lrs) >= 40 and lr == cfg.optim.lr:
            return 9.0, 1.0
        return 2.2 + 0.1 * (len(lrs) % 3), 0.0

    monkeypatch.setattr(ft, "_train_step", plateau_step)
    torch.manual_seed(0)
    model = SvbrdfUNet(NetConfig(ngf=4))
    cfg = FinetuneConfig(iterations=60).updated(saturation_share=0.0)  # the plateau test alone
    history = finetune(model, [generate(1, 64)], cfg)
    first_bad = 40
    assert history.rollbacks == [first_bad + cfg.guard.plateau_patience - 1]
    assert lrs[-1] == cfg.optim.lr / 2 and max(history.losses[-10:]) < 3
    # The saturation test alone catches it sooner.
    lrs.clear()
    history = finetune(
        model, [generate(1, 64)], FinetuneConfig(iterations=60).updated(plateau_factor=0)
    )
    assert history.rollbacks == [first_bad + cfg.guard.collapse_patience - 1]


def test_divergence_guard_can_be_turned_off():
    model = torch.nn.Linear(2, 2)
    guard = _DivergenceGuard(
        GuardConfig(collapse_factor=0.0), model, torch.optim.Adam(model.parameters())
    )
    assert guard.snapshot is None
    assert not any(guard.after_step(s, 0.5 if s < 30 else 50.0) for s in range(1, 60))


# ---------------------------------------------------------------------- training light
def test_training_input_is_the_input_scene_unless_photo_lighting_is_asked_for():
    from swatch.render.photo_lighting import render_photo_lighting
    from swatch.render.scenes import render_input
    from swatch.synth.procedural import generate
    from swatch.train.finetune import LightingConfig, render_training_input

    m = generate(7, 32)

    def seeded():
        return torch.Generator().manual_seed(5)

    # photo_lighting 0 draws no extra number: the same stream as before the option existed.
    assert torch.equal(
        render_training_input(m, LightingConfig(), seeded()), render_input(m, seeded())
    )
    g = seeded()
    torch.rand((), generator=g)  # the draw that decides the lighting
    want = render_photo_lighting(m, g)
    assert torch.equal(render_training_input(m, LightingConfig(photo_lighting=1.0), seeded()), want)


def test_photo_lighting_is_a_setting_and_is_checked():
    from swatch.errors import ParameterError
    from swatch.train.finetune import FinetuneConfig

    cfg = FinetuneConfig().updated(photo_lighting=0.5)
    assert cfg.lighting.photo_lighting == 0.5 and cfg.to_dict()["lighting"]["photo_lighting"] == 0.5
    with pytest.raises(ParameterError, match="photo_lighting"):
        FinetuneConfig().updated(photo_lighting=1.5)
