"""swatch.train.ssim: the banded-blur MS-SSIM must equal pytorch-msssim's, value and gradient."""

import sys

import pytest
import pytorch_msssim
import torch
import torch.nn.functional as F

from swatch.train import ssim as fast

LIBRARY = sys.modules["pytorch_msssim.ssim"]


def test_banded_matrix_is_a_valid_convolution():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 37, generator=g, dtype=torch.float64)
    kernel = torch.rand(5, generator=g, dtype=torch.float64)
    expected = F.conv1d(x[:, None], kernel.view(1, 1, -1))[:, 0]
    torch.testing.assert_close(x @ fast.banded_matrix(37, kernel), expected)
    with pytest.raises(ValueError, match="kernel"):
        fast.banded_matrix(4, kernel)


@pytest.mark.parametrize("shape", [(3, 3, 256, 256), (2, 3, 231, 200)])
def test_ms_ssim_and_its_gradient_equal_the_library(shape):
    g = torch.Generator().manual_seed(1)
    x = torch.rand(*shape, generator=g, dtype=torch.float64, requires_grad=True)
    y = (x.detach() + 0.2 * torch.rand(*shape, generator=g, dtype=torch.float64)).clamp(0, 1)
    expected = pytorch_msssim.ms_ssim(x, y, data_range=1.0)
    (grad_expected,) = torch.autograd.grad(expected, x)
    got = fast.ms_ssim(x, y, data_range=1.0)
    (grad_got,) = torch.autograd.grad(got, x)
    torch.testing.assert_close(got, expected, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(grad_got, grad_expected, rtol=1e-8, atol=1e-12)


def test_the_library_filter_is_restored_even_when_the_call_fails():
    original = LIBRARY.gaussian_filter
    with pytest.raises(AssertionError):  # the library refuses images under 161 px
        fast.ms_ssim(torch.rand(1, 3, 64, 64), torch.rand(1, 3, 64, 64))
    assert LIBRARY.gaussian_filter is original
    fast.ms_ssim(torch.rand(1, 3, 176, 176), torch.rand(1, 3, 176, 176))
    assert LIBRARY.gaussian_filter is original


def test_volumes_and_per_channel_windows_use_the_library_filter():
    g = torch.Generator().manual_seed(2)
    volume = torch.rand(1, 2, 12, 12, 12, generator=g)
    win = torch.rand(2, 1, 1, 1, 5, generator=g)
    torch.testing.assert_close(
        fast.banded_gaussian_filter(volume, win), fast._LIBRARY_FILTER(volume, win)
    )
    image = torch.rand(1, 2, 12, 12, generator=g)
    mixed = torch.rand(2, 1, 1, 5, generator=g)  # two different kernels
    torch.testing.assert_close(
        fast.banded_gaussian_filter(image, mixed), fast._LIBRARY_FILTER(image, mixed)
    )
