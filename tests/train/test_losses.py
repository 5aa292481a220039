"""The fine-tune loss (swatch.train.losses): compiled renders give the eager loss, and a failing
compiler falls back to eager."""

import pytest
import torch

from swatch.render.scenes import render_loss_views, sample_loss_views
from swatch.synth import generate
from swatch.train import losses


def _loss_and_grad(loss_fn, seed: int = 0) -> tuple[float, torch.Tensor]:
    target = generate(1, 256)
    pred = generate(2, 256)
    raw = pred.normal.clone().requires_grad_()
    pred = type(pred)(raw, pred.diffuse, pred.roughness, pred.specular)
    views = sample_loss_views(1, torch.Generator().manual_seed(seed))
    total = loss_fn(pred, target, views, True, 3, 1.0).total
    total.backward()
    return float(total.detach()), raw.grad


def test_compiled_renders_give_the_eager_loss_and_gradient():
    eager, eager_grad = _loss_and_grad(losses.make_loss())
    compiled, compiled_grad = _loss_and_grad(losses.make_loss(compile_render=True))
    assert compiled == pytest.approx(eager, rel=1e-5)
    assert torch.allclose(compiled_grad, eager_grad, rtol=1e-3, atol=1e-7)
    assert eager_grad.abs().max() > 0  # the loss does reach the normals


def test_a_failing_compiler_falls_back_to_the_eager_renders(monkeypatch):
    def broken(fn, **kwargs):
        def run(*args):
            raise RuntimeError("no C++ compiler")

        return run

    monkeypatch.setattr(losses, "_COMPILED", {})
    monkeypatch.setattr(torch, "compile", broken)
    render = losses.compiled_render()
    target = generate(1, 256)
    views = sample_loss_views(1, torch.Generator().manual_seed(0))
    with pytest.warns(UserWarning, match="compile of the loss renders failed"):
        first = render(target, views)
    assert torch.equal(first, render_loss_views(target, views))
    assert torch.equal(render(target, views), first)  # and stays eager without a new warning
