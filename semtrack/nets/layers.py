"""Building blocks of the ray networks: normalised convolutions, the small CPU backbone, and
single-head attention."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def norm_layer(kind: str, channels: int) -> nn.Module:
    """BatchNorm2d, or GroupNorm with groups of 8 channels (``NetConf.norm``)."""
    if kind == "group":
        return nn.GroupNorm(max(1, channels // 8), channels)
    return nn.BatchNorm2d(channels)


class ConvNormReLU(nn.Module):
    """conv (with bias, as the reference's ConvBn) -> norm -> ReLU; parameters ``conv.*``, ``bn.*``."""

    def __init__(
        self,
        cin: int,
        cout: int,
        kernel: int = 3,
        stride: int = 1,
        dilation: int = 1,
        norm: str = "batch",
        bias: bool = True,
        relu: bool = True,
    ):
        super().__init__()
        self.conv = nn.Conv2d(
            cin, cout, kernel, stride=stride, padding=dilation * (kernel // 2), dilation=dilation, bias=bias
        )
        self.bn = norm_layer(norm, cout)
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.bn(self.conv(x))
        return F.relu(x) if self.relu else x


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a residual connection (ResNet's basic block)."""

    def __init__(self, channels: int, dilation: int = 1, norm: str = "batch"):
        super().__init__()
        self.a = ConvNormReLU(channels, channels, 3, dilation=dilation, norm=norm, bias=False)
        self.b = ConvNormReLU(channels, channels, 3, dilation=dilation, norm=norm, bias=False, relu=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.b(self.a(x)))


class SmallBackbone(nn.Module):
    """A CPU backbone: strided stages to 1/16 for context, then a top-down path (FPN-like) back
    to 1/4, where a 160-pixel-wide image gives the 40 columns of the 40 rays.

    Channels (width 1.0): 24 (1/2), 32 (1/4), 64 (1/8), 128 (1/16); output ``out_channels`` (128)
    at 1/4 resolution after a depthwise 3x3 smoothing of the top-down sum.
    """

    def __init__(self, width: float = 1.0, norm: str = "batch"):
        super().__init__()
        c0, c1, c2, c3 = (max(8, int(round(c * width / 8)) * 8) for c in (24, 32, 64, 128))
        self.stem = ConvNormReLU(3, c0, 3, stride=2, norm=norm, bias=False)
        self.down1 = ConvNormReLU(c0, c1, 3, stride=2, norm=norm, bias=False)
        self.block1 = BasicBlock(c1, norm=norm)
        self.down2 = ConvNormReLU(c1, c2, 3, stride=2, norm=norm, bias=False)
        self.block2 = nn.Sequential(BasicBlock(c2, norm=norm), BasicBlock(c2, dilation=2, norm=norm))
        self.down3 = ConvNormReLU(c2, c3, 3, stride=2, norm=norm, bias=False)
        self.block3 = nn.Sequential(BasicBlock(c3, norm=norm), BasicBlock(c3, dilation=2, norm=norm))
        self.lat2 = ConvNormReLU(c2, c3, 1, norm=norm, bias=False, relu=False)
        self.lat1 = ConvNormReLU(c1, c3, 1, norm=norm, bias=False, relu=False)
        self.smooth = nn.Sequential(
            nn.Conv2d(c3, c3, 3, padding=1, groups=c3, bias=False), norm_layer(norm, c3), nn.ReLU()
        )
        self.out_channels = c3
        self.output_stride = 4
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f1 = self.block1(self.down1(self.stem(x)))
        f2 = self.block2(self.down2(f1))
        f3 = self.block3(self.down3(f2))
        p2 = F.relu(self.lat2(f2) + F.interpolate(f3, size=f2.shape[-2:], mode="nearest"))
        p1 = F.relu(self.lat1(f1) + F.interpolate(p2, size=f1.shape[-2:], mode="nearest"))
        return self.smooth(p1)


def attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, quirk: bool = False):
    """Single-head attention. ``quirk``: divide the scores by D^2 (F3Loc's and the reference's
    depth net) instead of sqrt(D); computed with the reference's einsums so that its published
    weights give its outputs to the last bits. Returns (output (N, L, D), weights (N, L, S))."""
    d = q.shape[-1]
    if quirk:
        scores = torch.einsum("nld,nsd->nls", q, k)
        w = torch.softmax(scores / (d**2), dim=2)
        return torch.einsum("nsd,nls->nld", v, w), w
    w = torch.softmax(torch.matmul(q, k.transpose(-1, -2)) / math.sqrt(d), dim=-1)
    return torch.matmul(w, v), w


class CrossAttention(nn.Module):
    """Single-head cross-attention with bias-free projections (``query_proj``, ``key_proj``,
    ``value_proj``), scaled by sqrt(D)."""

    def __init__(self, dim: int):
        super().__init__()
        self.query_proj = nn.Linear(dim, dim, bias=False)
        self.key_proj = nn.Linear(dim, dim, bias=False)
        self.value_proj = nn.Linear(dim, dim, bias=False)

    def forward(self, queries: torch.Tensor, keys: torch.Tensor, values: torch.Tensor):
        q, k, v = self.query_proj(queries), self.key_proj(keys), self.value_proj(values)
        scores = torch.matmul(q, k.transpose(-1, -2)) / (q.shape[-1] ** 0.5)
        w = torch.softmax(scores, dim=-1)
        return torch.matmul(w, v), w


class SelfAttentionBlock(nn.Module):
    """Post-norm single-head self-attention block: x = LN1(x + Attn(x)); x = LN2(x + FFN(x)),
    FFN dim -> 4 dim -> dim."""

    def __init__(self, dim: int, ffn_multiplier: int = 4):
        super().__init__()
        self.attn_layer = CrossAttention(dim)
        self.ln1 = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, dim * ffn_multiplier), nn.ReLU(), nn.Linear(dim * ffn_multiplier, dim))
        self.ln2 = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.ln1(x + self.attn_layer(x, x, x)[0])
        return self.ln2(x + self.ffn(x))


class Branch(nn.Module):
    """Self-attention block, then an MLP dim -> 128 -> 64 -> outputs (``mlp.0``, ``mlp.3``, ``mlp.6``)."""

    def __init__(self, dim: int, outputs: int):
        super().__init__()
        self.self_attn = SelfAttentionBlock(dim)
        self.mlp = nn.Sequential(
            nn.Linear(dim, 128),
            nn.ReLU(),
            nn.Dropout(0.0),
            nn.Linear(128, 64),
            nn.ReLU(),
            nn.Dropout(0.0),
            nn.Linear(64, outputs),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.self_attn(x))
