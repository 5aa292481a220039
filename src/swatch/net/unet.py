"""The Deschaintre et al. 2018/2020 SVBRDF U-Net with its global-feature track (docs/design.md
§4.1).

Eight stride-2 4×4 down-convs (reflect padding, no bias), instance norm on e2–e7, LeakyReLU(0.2)
pre-activations, decoder of bilinear ×2 + two 3×3 convs (no nonlinearity between them), skip
concatenation, dropout 0.5 on d8–d6 (training only: unlike the original code, inference is
deterministic), and a fully-connected "global" track that reads the pre-norm mean of every layer
and injects a per-channel bias after its norm. The width is one number, ``ngf``; ``ngf = 64`` is
the paper's network (57,301,209 parameters).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from swatch.maps import Svbrdf
from swatch.shapes import check_shape

# Each down-conv halves the size and e8 must keep ≥ 1 pixel: inputs are multiples of 256.
SIZE_MULTIPLE = 256
OUTPUT_CHANNELS = 9


@dataclass(frozen=True)
class NetConfig:
    """Architecture hyper-parameters, stored in every weights file's JSON sidecar."""

    ngf: int = 16
    dropout: float = 0.5
    in_channels: int = 3
    out_channels: int = OUTPUT_CHANNELS

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, NetConfig] = {
    # The paper's network: ngf 64, ≈57 M parameters (≈10.7 s per 512² train step on 2 cores).
    "paper": NetConfig(ngf=64),
    # Half width: ≈14 M parameters.
    "medium": NetConfig(ngf=32),
    # The default: ≈3.6 M parameters, sized for minutes-long fine-tuning on 2 CPU cores.
    "compact": NetConfig(ngf=16),
    # For tests and smoke runs only: learns nothing useful.
    "tiny": NetConfig(ngf=4),
}


class _GlobalFC(nn.Module):
    """y = SELU(W x + b) with the reference initialisation (W ~ N(0, √(1/in)), b ~ N(0, 0.002))."""

    def __init__(self, n_in: int, n_out: int):
        super().__init__()
        self.linear = nn.Linear(n_in, n_out)
        nn.init.normal_(self.linear.weight, 0.0, math.sqrt(1.0 / n_in))
        nn.init.normal_(self.linear.bias, 0.0, 0.002)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.selu(self.linear(x))


def _injection(n_in: int, n_out: int) -> nn.Linear:
    lin = nn.Linear(n_in, n_out, bias=False)
    nn.init.normal_(lin.weight, 0.0, 0.01 * math.sqrt(1.0 / n_in))
    return lin


class _InstanceNorm(nn.Module):
    """Per-sample, per-channel normalisation with γ ~ N(1, 0.02), β = 0, biased variance."""

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(channels) * 0.02 + 1.0)
        self.bias = nn.Parameter(torch.zeros(channels))
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.instance_norm(x, weight=self.weight, bias=self.bias, eps=self.eps)


def _conv(n_in: int, n_out: int, k: int, stride: int = 1) -> nn.Conv2d:
    conv = nn.Conv2d(n_in, n_out, k, stride=stride, bias=False)
    nn.init.normal_(conv.weight, 0.0, 0.02)
    return conv


class _Down(nn.Module):
    def __init__(self, n_in: int, n_out: int):
        super().__init__()
        self.conv = _conv(n_in, n_out, 4, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(F.pad(x, (1, 1, 1, 1), mode="reflect"))


class _Up(nn.Module):
    def __init__(self, n_in: int, n_out: int):
        super().__init__()
        self.conv1 = _conv(n_in, n_out, 3)
        self.conv2 = _conv(n_out, n_out, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)
        x = self.conv1(F.pad(x, (1, 1, 1, 1), mode="reflect"))
        # TF "symmetric" padding of 1 px equals replicate padding.
        return self.conv2(F.pad(x, (1, 1, 1, 1), mode="replicate"))


class SvbrdfUNet(nn.Module):
    """Photo tile (log-encoded, [−1, 1]) → 9 tanh channels ``[n_x, n_y, d(3), r, s(3)]``.

    Args:
        config: width and dropout.

    Example:
        >>> net = SvbrdfUNet(NetConfig(ngf=4)).eval()
        >>> net(torch.zeros(1, 3, 256, 256)).shape
        torch.Size([1, 9, 256, 256])
    """

    def __init__(self, config: NetConfig | None = None):
        super().__init__()
        self.config = config or NetConfig()
        c = self.config.ngf
        enc = [c, 2 * c, 4 * c, 8 * c, 8 * c, 8 * c, 8 * c, 8 * c]  # e1..e8
        dec = [8 * c, 8 * c, 8 * c, 8 * c, 4 * c, 2 * c, c]  # d8..d2
        g_enc = [2 * c, 4 * c, 8 * c, 8 * c, 8 * c, 8 * c, 8 * c, 8 * c]  # g1, after e2..e8
        g_dec = [8 * c, 8 * c, 8 * c, 8 * c, 4 * c, 2 * c, c]  # after d8..d2

        self.down = nn.ModuleList(
            [_Down(self.config.in_channels, enc[0])]
            + [_Down(enc[i - 1], enc[i]) for i in range(1, 8)]
        )
        self.enc_norm = nn.ModuleList([_InstanceNorm(enc[i]) for i in range(1, 7)])  # e2..e7
        self.global_in = _GlobalFC(self.config.in_channels, g_enc[0])
        self.enc_global = nn.ModuleList(
            [_GlobalFC(g_enc[i - 1] + enc[i], g_enc[i]) for i in range(1, 8)]
        )
        self.enc_inject = nn.ModuleList([_injection(g_enc[i - 1], enc[i]) for i in range(1, 8)])

        skips = enc[::-1]  # e8, e7, ..., e1
        self.up = nn.ModuleList()
        self.dec_norm = nn.ModuleList()
        self.dec_global = nn.ModuleList()
        self.dec_inject = nn.ModuleList()
        g_prev = g_enc[-1]
        n_in = enc[-1]
        for i, n_out in enumerate(dec):
            self.up.append(_Up(n_in, n_out))
            self.dec_norm.append(_InstanceNorm(n_out))
            self.dec_inject.append(_injection(g_prev, n_out))
            self.dec_global.append(_GlobalFC(g_prev + n_out, g_dec[i]))
            g_prev = g_dec[i]
            n_in = n_out + skips[i + 1]
        self.out_up = _Up(n_in, self.config.out_channels)
        self.out_inject = _injection(g_prev, self.config.out_channels)
        self.dropout = nn.Dropout(self.config.dropout)
        self.n_dropout = 3  # d8, d7, d6

    @staticmethod
    def _bias(lin: nn.Linear, g: torch.Tensor) -> torch.Tensor:
        return lin(g)[:, :, None, None]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        check_shape(x, f"B,{self.config.in_channels},H,W", name="x")
        if x.shape[2] % SIZE_MULTIPLE or x.shape[3] % SIZE_MULTIPLE:
            raise ValueError(
                f"input height and width must be multiples of {SIZE_MULTIPLE}, got {list(x.shape[2:])}"
            )
        g = self.global_in(x.mean((2, 3)))
        feats = [self.down[0](x)]
        for i in range(1, 8):
            h = self.down[i](F.leaky_relu(feats[-1], 0.2))
            bias = self._bias(self.enc_inject[i - 1], g)
            if i < 7:
                mu = h.mean((2, 3))
                h = self.enc_norm[i - 1](h) + bias
            else:  # e8 has no norm; its mean is taken after the injection
                h = h + bias
                mu = h.mean((2, 3))
            g = self.enc_global[i - 1](torch.cat([g, mu], 1))
            feats.append(h)

        d = feats[-1]
        for i in range(len(self.up)):
            h = self.up[i](F.leaky_relu(d, 0.2))
            mu = h.mean((2, 3))
            h = self.dec_norm[i](h) + self._bias(self.dec_inject[i], g)
            if i < self.n_dropout:
                h = self.dropout(h)
            g = self.dec_global[i](torch.cat([g, mu], 1))
            d = torch.cat([h, feats[-2 - i]], 1)
        out = self.out_up(F.leaky_relu(d, 0.2)) + self._bias(self.out_inject, g)
        return torch.tanh(out)

    def predict(self, encoded: torch.Tensor) -> Svbrdf:
        """Forward and decode to an :class:`Svbrdf`."""
        return Svbrdf.from_network(self(encoded))

    def scale_relief_(self, gain: float) -> SvbrdfUNet:
        """Multiply the pre-tanh ``n_x, n_y`` outputs by ``gain`` in place, by editing weights.

        Exact: the last 3×3 conv and the global injection are linear in those two channels and
        only the tanh follows them. Where one photo leaves relief ambiguous, a damped reading has
        the lower RMSE (the conditional mean of the possible reliefs is flatter than any one of
        them); ``gain`` 0 gives flat normals.

        Args:
            gain: factor ≥ 0.

        Returns:
            The same module.
        """
        if not (math.isfinite(gain) and gain >= 0):
            raise ValueError(f"relief gain must be a finite number ≥ 0, got {gain}")
        with torch.no_grad():
            self.out_up.conv2.weight[:2] *= gain
            self.out_inject.weight[:2] *= gain
        return self


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
