"""Fine-tuning (swatch.train.finetune): rate schedule, optional crop windows, albedo gain, photo term."""

import math

import pytest
import torch

import swatch.train.finetune as finetune_module
from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.render.lights import PointLight
from swatch.render.scenes import render_input
from swatch.synth import generate
from swatch.train.finetune import (
    FinetuneConfig,
    FinetuneHistory,
    _DivergenceGuard,
    _guard_gradients,
    _ReadoutBoost,
    finetune,
    finetune_learning_rate,
    shrink_perturb,
)


def test_default_rate_is_constant():
    cfg = FinetuneConfig(iterations=50)
    assert {finetune_learning_rate(cfg, s) for s in range(1, 51)} == {cfg.lr}


def test_cosine_decay_runs_from_lr_to_the_final_ratio():
    cfg = FinetuneConfig(iterations=101, lr=1e-3, lr_final_ratio=0.1)
    rates = [finetune_learning_rate(cfg, s) for s in range(1, 102)]
    assert rates[0] == pytest.approx(1e-3)
    assert rates[-1] == pytest.approx(1e-4)
    assert rates[50] == pytest.approx(0.5 * (1e-3 + 1e-4))  # half way down the cosine
    assert all(a >= b for a, b in zip(rates, rates[1:], strict=False))


def test_warmup_ramps_linearly_and_does_not_depend_on_the_run_length():
    short, long = (FinetuneConfig(iterations=n, lr=1e-3, warmup_steps=10) for n in (20, 500))
    rates = [finetune_learning_rate(short, s) for s in range(1, 21)]
    assert rates[0] == pytest.approx(1e-4) and rates[4] == pytest.approx(5e-4)
    assert rates[9:] == [1e-3] * 11
    assert rates == [finetune_learning_rate(long, s) for s in range(1, 21)]


def test_negative_warmup_is_refused():
    with pytest.raises(SwatchError, match="warmup_steps"):
        FinetuneConfig(warmup_steps=-1).check()


def test_boost_falls_linearly_to_the_rate_and_does_not_depend_on_the_run_length():
    short, long = (
        FinetuneConfig(iterations=n, lr=1e-3, boost=3.0, boost_steps=11) for n in (20, 500)
    )
    rates = [finetune_learning_rate(short, s) for s in range(1, 21)]
    assert rates[0] == pytest.approx(3e-3) and rates[5] == pytest.approx(2e-3)
    assert rates[10:] == [1e-3] * 10
    assert rates == [finetune_learning_rate(long, s) for s in range(1, 21)]


@pytest.mark.parametrize(
    "field, value",
    [("boost", 0.0), ("boost", math.nan), ("boost_steps", -1), ("head_lr_scale", 0.0),
     ("head_lr_scale", math.inf), ("head_boost_steps", -2)],
)  # fmt: skip
def test_bad_boost_settings_are_refused(field, value):
    with pytest.raises(SwatchError, match=field.split("_")[0]):
        FinetuneConfig(**{field: value}).check()


def _one_step(head_lr_scale: float) -> SvbrdfUNet:
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4))
    cfg = FinetuneConfig(
        iterations=1, seed=0, head_lr_scale=head_lr_scale, head_boost_steps=0, collapse_factor=0
    )
    finetune(net, [generate(1, 64)], cfg)
    return net


def test_read_out_rate_scales_only_the_non_normal_rows_of_the_last_layers():
    torch.manual_seed(0)
    start = SvbrdfUNet(NetConfig(ngf=4)).state_dict()
    plain, boosted = _one_step(1.0).state_dict(), _one_step(10.0).state_dict()
    scaled = ("out_up.conv2.weight", "out_inject.weight")
    for name in scaled:
        step = plain[name] - start[name]
        assert step[2:].abs().sum() > 0  # the step moved the read-out at all
        torch.testing.assert_close(boosted[name][2:] - start[name][2:], 10 * step[2:])
        torch.testing.assert_close(boosted[name][:2], plain[name][:2], rtol=0, atol=0)
    for name in plain:  # Adam's first step is the same elsewhere
        if name not in scaled:
            torch.testing.assert_close(boosted[name], plain[name], rtol=0, atol=0)


def test_read_out_boost_can_fall_to_the_plain_rate():
    cfg = FinetuneConfig(head_lr_scale=10.0, head_boost_steps=100)
    boost = _ReadoutBoost(SvbrdfUNet(NetConfig(ngf=4)), cfg)
    assert boost.scale(1) == 10.0 and boost.scale(51) == pytest.approx(5.5)
    assert boost.scale(101) == boost.scale(400) == 1.0
    steady = FinetuneConfig(head_lr_scale=3.0, head_boost_steps=0)
    constant = _ReadoutBoost(SvbrdfUNet(NetConfig(ngf=4)), steady)
    assert constant.scale(1) == constant.scale(1000) == 3.0


def test_shrink_perturb_mixes_only_conv_and_linear_weights_with_a_seeded_fresh_net():
    torch.manual_seed(3)
    prior = SvbrdfUNet(NetConfig(ngf=4))
    before = {n: p.detach().clone() for n, p in prior.named_parameters()}
    torch.manual_seed(11)
    fresh = dict(SvbrdfUNet(NetConfig(ngf=4)).named_parameters())
    state = torch.random.get_rng_state()
    shrink_perturb(prior, 0.5, 0.3, seed=11)
    assert torch.equal(torch.random.get_rng_state(), state)  # the global RNG is left alone
    changed = 0
    for name, p in prior.named_parameters():
        if p.ndim >= 2:
            torch.testing.assert_close(p, 0.5 * before[name] + 0.3 * fresh[name])
            changed += 1
        else:  # norm gains/offsets and biases keep the prior's values
            assert torch.equal(p, before[name]), name
    assert changed > 10


def test_shrink_perturb_is_a_no_op_at_one_and_zero_and_refuses_bad_factors():
    net = SvbrdfUNet(NetConfig(ngf=4))
    before = [p.detach().clone() for p in net.parameters()]
    shrink_perturb(net, 1.0, 0.0, seed=0)
    assert all(torch.equal(a, b) for a, b in zip(before, net.parameters(), strict=True))
    with pytest.raises(ValueError, match="shrink"):
        shrink_perturb(net, 0.0, 0.1, seed=0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("prior_shrink", 0.0),
        ("prior_shrink", 1.5),
        ("prior_shrink", math.nan),
        ("prior_perturb", -0.1),
        ("prior_perturb", 2.0),
        ("prior_perturb", math.inf),
    ],
)
def test_bad_shrink_perturb_settings_are_refused(field, value):
    with pytest.raises(SwatchError, match=field):
        FinetuneConfig(**{field: value}).check()


@pytest.mark.parametrize("ratio", [0.0, -0.5, 1.5, math.nan])
def test_bad_final_ratio_is_refused(ratio):
    with pytest.raises(SwatchError, match="lr_final_ratio"):
        FinetuneConfig(lr_final_ratio=ratio).check()


def _windows_drawn(monkeypatch, cfg: FinetuneConfig, photo_shape) -> list:
    windows = []
    real = finetune_module.render_input

    def spy(svbrdf, generator=None, **kw):
        windows.append(kw.get("window"))
        return real(svbrdf, generator, **kw)

    monkeypatch.setattr(finetune_module, "render_input", spy)
    torch.manual_seed(0)
    finetune(SvbrdfUNet(NetConfig(ngf=4)), [generate(1, 64)], cfg, photo_shape=photo_shape)
    return windows


def test_crops_are_rendered_as_windows_of_the_photo(monkeypatch):
    cfg = FinetuneConfig(iterations=3, seed=0, match_photo_footprint=True)
    windows = _windows_drawn(monkeypatch, cfg, (768, 1024))
    assert len(windows) == 3 and all(w is not None for w in windows)
    assert {w.photo_long_side for w in windows} == {1024}
    assert len({(w.center_x, w.center_y) for w in windows}) == 3  # a new place every step
    # The crop (256 px at a 1024-px photo's pitch) stays inside the photo's plane.
    assert all(abs(w.center_x) <= 1 - 255 / 1023 + 1e-6 for w in windows)
    assert all(abs(w.center_y) <= 767 / 1023 - 255 / 1023 + 1e-6 for w in windows)


@pytest.mark.parametrize(
    ("match", "photo_shape"),
    [(None, (768, 1024)), (False, (768, 1024)), (True, None), (True, (200, 256))],
)
def test_whole_plane_crops_without_a_larger_photo_or_when_disabled(monkeypatch, match, photo_shape):
    cfg = FinetuneConfig(iterations=2, seed=0)
    if match is not None:  # None: the default (off)
        cfg.match_photo_footprint = match
    assert _windows_drawn(monkeypatch, cfg, photo_shape) == [None, None]


@pytest.mark.parametrize("jitter", [-0.1, 1.5, math.nan])
def test_bad_albedo_jitter_is_refused(jitter):
    with pytest.raises(SwatchError, match="albedo_jitter"):
        FinetuneConfig(albedo_jitter=jitter).check()


def test_albedo_jitter_changes_the_targets_only_when_on(monkeypatch):
    seen = []
    real = finetune_module.render_input

    def spy(svbrdf, generator=None, **kw):
        seen.append(svbrdf.diffuse.mean().item())
        return real(svbrdf, generator, **kw)

    monkeypatch.setattr(finetune_module, "render_input", spy)
    runs = {}
    for jitter in (0.0, 0.3):
        seen.clear()
        torch.manual_seed(0)
        cfg = FinetuneConfig(iterations=2, seed=0, albedo_jitter=jitter)
        finetune(SvbrdfUNet(NetConfig(ngf=4)), [generate(1, 64)], cfg)
        runs[jitter] = list(seen)
    assert runs[0.0] != runs[0.3]


@pytest.mark.parametrize(
    ("field", "value"),
    [("photo_weight", -1.0), ("photo_weight", math.inf), ("photo_light_lr", 0.0)],
)
def test_bad_photo_term_settings_are_refused(field, value):
    with pytest.raises(SwatchError, match=field):
        FinetuneConfig(**{field: value}).check()


class _Constant(torch.nn.Module):
    """A "network" that predicts one known material everywhere (a zero-weight parameter keeps
    the optimiser and backward pass as with a real net)."""

    def __init__(self, material: Svbrdf):
        super().__init__()
        self.out = material.to_network()
        self.zero = torch.nn.Parameter(torch.zeros(()))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = self.out[:, :, : x.shape[2], : x.shape[3]]
        return c.expand(x.shape[0], -1, -1, -1) + 0 * self.zero


def test_photo_term_fits_the_photo_light_when_the_material_is_right():
    material = Svbrdf.constant(1, 320, 384, diffuse=0.45, specular=0.04, roughness=0.6)
    truth = torch.tensor([[[0.7, -0.4, 1.9]]])
    photo = render_input(
        material, light=PointLight(truth, torch.full((1, 1, 1), 5.0)), noise=False, bits=None
    )
    # The exemplar loss is constant here; its cheapest settings keep the test fast.
    cfg = FinetuneConfig(iterations=40, seed=0, photo_weight=1.0, photo_light_lr=0.05)
    cfg.n_diffuse, cfg.n_specular, cfg.ssim_views = 1, 1, 0
    history = finetune(_Constant(material), [material.crop(0, 0, 256, 256)], cfg, photo=photo)
    assert len(history.photo_losses) == 40
    assert history.photo_losses[-1] < 0.1 * history.photo_losses[0]
    fitted = torch.tensor(history.photo_light)
    start = torch.tensor([0.0, 0.0, 2.197])
    assert float((fitted - truth.flatten()).norm()) < 0.1 * float((start - truth.flatten()).norm())


@pytest.mark.parametrize(("weight", "size"), [(0.0, 300), (1.0, 200), (1.0, None)])
def test_photo_term_is_off_without_weight_or_a_large_enough_photo(weight, size):
    photo = None if size is None else torch.rand(1, 3, size, size)
    cfg = FinetuneConfig(iterations=2, seed=0, photo_weight=weight)
    torch.manual_seed(0)
    history = finetune(SvbrdfUNet(NetConfig(ngf=4)), [generate(1, 64)], cfg, photo=photo)
    assert history.photo_losses == [] and history.photo_light is None


def _optimiser_with_grads(*grads: list[float]) -> torch.optim.Optimizer:
    params = [torch.nn.Parameter(torch.zeros(len(g))) for g in grads]
    for p, g in zip(params, grads, strict=True):
        p.grad = torch.tensor(g)
    return torch.optim.Adam(params)


def test_gradient_guard_leaves_ordinary_steps_alone_clips_spikes_and_skips_non_finite():
    history = FinetuneHistory()
    opt = _optimiser_with_grads([3.0, 4.0], [0.0])
    assert _guard_gradients(opt, 10.0, history)
    assert opt.param_groups[0]["params"][0].grad.tolist() == [3.0, 4.0]  # bit for bit
    opt = _optimiser_with_grads([300.0, 400.0], [0.0])
    assert _guard_gradients(opt, 10.0, history)
    assert float(opt.param_groups[0]["params"][0].grad.norm()) == pytest.approx(10.0, rel=1e-4)
    assert (history.clipped_steps, history.skipped_steps) == (1, 0)
    for ceiling in (10.0, 0.0):
        opt = _optimiser_with_grads([1.0, math.inf], [0.0])
        assert not _guard_gradients(opt, ceiling, history)
        assert all(p.grad is None for p in opt.param_groups[0]["params"])
    assert (history.clipped_steps, history.skipped_steps) == (1, 2)


def _tiny_run(**overrides) -> tuple[dict, FinetuneHistory]:
    torch.manual_seed(0)
    model = SvbrdfUNet(NetConfig(ngf=4))
    cfg = FinetuneConfig(iterations=3, seed=0, **overrides)
    history = finetune(model, [generate(1, 64)], cfg)
    return {k: v.clone() for k, v in model.state_dict().items()}, history


def test_a_ceiling_no_step_reaches_changes_nothing_and_a_low_one_clips_every_step():
    free, _ = _tiny_run()  # the default: no ceiling
    high, h_high = _tiny_run(max_grad_norm=1e12)
    low, h_low = _tiny_run(max_grad_norm=1e-3)
    assert all(torch.equal(free[k], high[k]) for k in free) and h_high.clipped_steps == 0
    assert h_low.clipped_steps == 3 and any(not torch.equal(free[k], low[k]) for k in free)
    with pytest.raises(SwatchError, match="max_grad_norm"):
        FinetuneConfig(max_grad_norm=-1.0).check()


def test_divergence_guard_restores_the_last_healthy_snapshot_after_a_collapse():
    model = torch.nn.Linear(2, 2)
    opt = torch.optim.Adam(model.parameters())
    guard = _DivergenceGuard(FinetuneConfig(), model, opt)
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


def test_divergence_guard_can_be_turned_off():
    model = torch.nn.Linear(2, 2)
    guard = _DivergenceGuard(
        FinetuneConfig(collapse_factor=0.0), model, torch.optim.Adam(model.parameters())
    )
    assert guard.snapshot is None
    assert not any(guard.after_step(s, 0.5 if s < 30 else 50.0) for s in range(1, 60))


def test_fine_tune_dropout_overrides_the_rate_during_training_and_restores_it():
    default, _ = _tiny_run()
    explicit, _ = _tiny_run(dropout=0.5)  # the pre-trained net's own rate
    off, _ = _tiny_run(dropout=0.0)
    assert all(torch.equal(default[k], explicit[k]) for k in default)
    assert any(not torch.equal(default[k], off[k]) for k in default)
    model = SvbrdfUNet(NetConfig(ngf=4))
    finetune(model, [generate(1, 64)], FinetuneConfig(iterations=1, dropout=0.0))
    assert model.dropout.p == 0.5


@pytest.mark.parametrize("rate", [-0.1, 1.0, math.nan])
def test_bad_fine_tune_dropout_is_refused(rate):
    with pytest.raises(SwatchError, match="dropout"):
        FinetuneConfig(dropout=rate).check()


def test_weight_average_returns_and_scores_the_moving_average_of_the_steps():
    decay = 0.5
    torch.manual_seed(0)
    model = SvbrdfUNet(NetConfig(ngf=4))
    trajectory = []

    def record(step, loss):
        trajectory.append({k: v.detach().clone() for k, v in model.named_parameters()})

    scored = {}

    def score(step, net):
        scored[step] = {k: v.detach().clone() for k, v in net.named_parameters()}

    cfg = FinetuneConfig(iterations=3, seed=0, weight_average=decay)
    finetune(model, [generate(1, 64)], cfg, on_step=record, checkpoints=(2,), on_checkpoint=score)
    # EMA of the weights after each step, started at the first step's weights.
    expected = dict(trajectory[0])
    averages = [dict(expected)]
    for weights in trajectory[1:]:
        expected = {k: decay * expected[k] + (1 - decay) * weights[k] for k in expected}
        averages.append(expected)
    for k, v in model.named_parameters():
        torch.testing.assert_close(v.detach(), averages[2][k])
        torch.testing.assert_close(scored[2][k], averages[1][k])
    assert any(not torch.equal(averages[2][k], trajectory[2][k]) for k in expected)


def test_weight_average_off_leaves_the_run_unchanged_and_bad_decays_are_refused():
    plain, _ = _tiny_run()
    off, _ = _tiny_run(weight_average=0.0)
    assert all(torch.equal(plain[k], off[k]) for k in plain)
    for decay in (-0.1, 1.0, math.nan):
        with pytest.raises(SwatchError, match="weight_average"):
            FinetuneConfig(weight_average=decay).check()
