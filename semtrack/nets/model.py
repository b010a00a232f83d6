"""The ray networks: one image -> 40 depth rays, 40 semantic rays and a room type.

``RayNet(conf)`` holds a *trunk* (ImageNet normalisation, backbone, a ConvNormReLU neck to 128
channels) and two heads, as the paper describes them:

* ``DepthHead`` (F3Loc's): the feature map pooled to 40 columns; one query per column (the
  column's mean feature + a 1-d positional encoding, Tanh MLP), keys and values from every cell
  (feature + 2-d positional encoding), single-head attention; its 128 outputs per column are
  logits over 128 depth bins spaced uniformly in ``d ** -0.2`` from 0.1 to 15 m; depth = the
  softmax expectation.
* ``SemanticHead`` (the paper's): cells projected to 48-d tokens + a positional embedding;
  40 learned ray queries and one CLS token attend to them through one shared single-head
  cross-attention; a self-attention block and an MLP per branch give the ray-class logits
  (N, 40, C) and the room-type logits (N, T).

With ``shared_trunk`` both heads read one trunk (semtrack's small model); otherwise each head
has its own (``depth_trunk``, ``sem_trunk``: the reference's two networks). ``forward`` takes
(N, 3, H, W) RGB in [0, 1] at the network's input size and returns a dict: ``depth`` (N, R)
metres, ``depth_prob`` (N, R, B), ``ray_logits`` (N, R, C), ``room_logits`` (N, T), and with
``depth_spread`` ``depth_b`` (N, R): the Laplace scale of each ray's log depth; with
``boundary_head`` ``floor_ratio`` and ``ceil_ratio`` (N, R): depth in units of the camera's
height above the floor and below the ceiling (and their spreads ``floor_b``, ``ceil_b``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .config import NetConf
from .encoders import ENCODERS, PyramidEncoder
from .layers import Branch, ConvNormReLU, CrossAttention, SmallBackbone, attention
from .resnet import resnet50

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


#: (bins, smallest, largest) of the boundary heads' ratios d / h and d / (H - h).
BOUNDARY_BINS = (64, 0.05, 25.0)


def depth_bins(conf: NetConf, device=None, bins: tuple[int, float, float] | None = None) -> torch.Tensor:
    """The B bin centres, metres: ``linspace(d_min ** h, d_max ** h, B) ** (1 / h)`` (``bins``:
    another (B, d_min, d_max))."""
    h = conf.depth_hyp
    n, lo, hi = bins or (conf.depth_bins, conf.d_min, conf.d_max)
    return torch.linspace(lo**h, hi**h, n, device=device) ** (1 / h)


#: the camera-height prior of a hand-held phone when nothing gives the height: median (m) and
#: spread of its log (the renderer draws 1.4-1.7 m, a quarter of views 0.8-2.2 m).
CAMERA_HEIGHT_PRIOR = (1.45, 0.12)


def fuse_log_depth(estimates: list[tuple[torch.Tensor, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Fuse depth estimates ``(depth, b)`` (b: the Laplace scale of log depth) in log space,
    each weighted by 1 / b^2; returns (depth, b) of the fusion, b = (sum 1 / b^2)^-1/2."""
    w = [1.0 / b.clamp_min(1e-4) ** 2 for _, b in estimates]
    total = torch.stack(w).sum(0)
    log_d = torch.stack([wi * torch.log(d.clamp_min(1e-3)) for wi, (d, _) in zip(w, estimates)]).sum(0) / total
    return torch.exp(log_d), total.rsqrt()


def geometric_depths(
    out: dict[str, torch.Tensor], height: torch.Tensor, height_log_std: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """The boundary heads' metric depths ``(depth, b)``: the floor's ``floor_ratio * h``, its
    spread widened by the camera height's uncertainty (``height_log_std``, the spread of log h),
    for a camera at ``height`` (N, 1) metres. (The ceiling head is trained and reported but not
    fused: the ceiling's height is not known.)"""
    b = out["floor_b"] + height_log_std if "floor_b" in out else torch.full_like(out["floor_ratio"], math.inf)
    return out["floor_ratio"] * height, b


def calibrated_depth(out: dict, calibration: dict | None, height: torch.Tensor | None = None) -> dict:
    """``out`` with its spreads multiplied by the checkpoint's calibration (``depth_spread_scale``,
    ``floor_spread_scale``) and, for a network with boundary heads and spreads, ``depth`` and
    ``depth_b`` replaced by the fusion of the learned depth with the floor head's geometric depth
    at camera ``height`` (N, 1) metres (None: ``CAMERA_HEIGHT_PRIOR``, with its spread); the
    learned depth stays as ``depth_learned``."""
    cal = calibration or {}
    out = dict(out)
    for name in ("depth", "floor"):
        if f"{name}_b" in out:
            out[f"{name}_b"] = out[f"{name}_b"] * float(cal.get(f"{name}_spread_scale", 1.0))
    if "floor_ratio" in out and "floor_b" in out and "depth_b" in out:
        d = out["depth"]
        if height is None:
            geo = geometric_depths(out, torch.full_like(d[:, :1], CAMERA_HEIGHT_PRIOR[0]), CAMERA_HEIGHT_PRIOR[1])
        else:
            geo = geometric_depths(out, torch.as_tensor(height, dtype=d.dtype).reshape(-1, 1).expand(d.shape[0], 1))
        out["depth_learned"] = d
        out["depth"], out["depth_b"] = fuse_log_depth([(d, out["depth_b"]), geo])
    return out


class Trunk(nn.Module):
    """Normalisation (buffers ``mean``, ``std``), backbone, neck -> (N, feat_channels, h, w)."""

    def __init__(self, conf: NetConf):
        super().__init__()
        self.mean: torch.Tensor
        self.std: torch.Tensor
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1))
        if conf.backbone == "resnet50":
            self.backbone: nn.Module = resnet50((False, False, True), features_only=True)
            norm = "batch"
        elif conf.backbone in ENCODERS:
            self.backbone = PyramidEncoder(conf.backbone, conf.feat_channels, conf.norm)
            norm = conf.norm
        else:
            self.backbone = SmallBackbone(conf.small_width, conf.norm)
            norm = conf.norm
        cin = int(self.backbone.out_channels)
        self.neck = ConvNormReLU(cin, conf.feat_channels, conf.neck_kernel, norm=norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.neck(self.backbone((x - self.mean) / self.std))


class DepthHead(nn.Module):
    """Per-column queries attending to all cells; depth as the expectation over bins."""

    def __init__(self, conf: NetConf, bins: tuple[int, float, float] | None = None):
        super().__init__()
        c, p = conf.feat_channels, conf.pos_channels
        b = bins[0] if bins else conf.depth_bins
        self.conf = conf
        self.pos_mlp_2d = nn.Sequential(nn.Linear(2, p), nn.Tanh(), nn.Linear(p, p), nn.Tanh())
        self.pos_mlp_1d = nn.Sequential(nn.Linear(1, p), nn.Tanh(), nn.Linear(p, p), nn.Tanh())
        self.q_proj = nn.Linear(c + p, b, bias=False)
        self.k_proj = nn.Linear(c + p, b, bias=False)
        self.v_proj = nn.Linear(c + p, b, bias=False)
        self.bins: torch.Tensor
        self.register_buffer("bins", depth_bins(conf, bins=bins), persistent=False)
        if conf.depth_spread:
            self.spread = nn.Sequential(nn.Linear(b, 32), nn.Tanh(), nn.Linear(32, 1))

    def forward(self, feat: torch.Tensor):
        x = F.adaptive_avg_pool2d(feat, (feat.shape[2], self.conf.num_rays))
        n, c, fh, fw = x.shape
        query = x.mean(dim=2).permute(0, 2, 1)  # (N, fW, C)
        cells = x.reshape(n, c, fh * fw).permute(0, 2, 1)  # (N, fH*fW, C), row-major
        pos_x = torch.linspace(0, 1, fw, device=x.device) - 0.5
        pos_y = torch.linspace(0, 1, fh, device=x.device) - 0.5
        if self.conf.reference_quirks:
            # the reference: meshgrid(x, y) has shape (fW, fH, 2); flattened it pairs cell
            # (row r, col c) = index r*fW + c with the encoding of (x_{i}, y_{j}), i*fH + j = r*fW + c.
            gx, gy = torch.meshgrid(pos_x, pos_y, indexing="ij")
        else:
            gy, gx = torch.meshgrid(pos_y, pos_x, indexing="ij")  # (fH, fW): cell (r, c) -> (x_c, y_r)
        pos2 = self.pos_mlp_2d(torch.stack((gx, gy), dim=-1)).reshape(1, -1, self.conf.pos_channels)
        cells = torch.cat((cells, pos2.expand(n, -1, -1)), dim=-1)
        pos1 = self.pos_mlp_1d(pos_x.reshape(-1, 1)).reshape(1, -1, self.conf.pos_channels)
        query = torch.cat((query, pos1.expand(n, -1, -1)), dim=-1)
        logits, w = attention(self.q_proj(query), self.k_proj(cells), self.v_proj(cells), self.conf.reference_quirks)
        prob = F.softmax(logits, dim=-1)
        depth = torch.sum(prob * self.bins, dim=-1)
        return depth, prob, logits, w

    def spread_of(self, logits: torch.Tensor) -> torch.Tensor:
        """The Laplace scale b of log depth per ray (N, R), from the bin logits' shape (their
        log-softmax, so a flat distribution can say "unsure"; detached: the spread never moves the
        depth)."""
        return F.softplus(self.spread(F.log_softmax(logits.detach(), dim=-1)).squeeze(-1)) + 1e-3


class SemanticHead(nn.Module):
    """Ray and room tokens by cross-attention over the cells, then a branch per task."""

    def __init__(self, conf: NetConf):
        super().__init__()
        d = conf.sem_dim
        self.conf = conf
        self.proj = nn.Linear(conf.feat_channels, d)
        self.pos_mlp = nn.Sequential(nn.Linear(2, d), nn.Tanh())
        self.cls_token = nn.Parameter(torch.randn(1, d))
        self.ray_queries = nn.Parameter(torch.randn(conf.num_rays, d))
        self.cross_attn = CrossAttention(d)
        self.ray_branch = Branch(d, conf.num_ray_classes)
        self.room_branch = Branch(d, conf.num_room_types)
        if conf.column_queries:
            self.col_proj = nn.Linear(conf.feat_channels, d)

    def forward(self, feat: torch.Tensor):
        n, c, fh, fw = feat.shape
        tokens = self.proj(feat.reshape(n, c, fh * fw).permute(0, 2, 1))
        gy, gx = torch.meshgrid(
            torch.linspace(-0.5, 0.5, fh, device=feat.device),
            torch.linspace(-0.5, 0.5, fw, device=feat.device),
            indexing="ij",
        )
        tokens = tokens + self.pos_mlp(torch.stack((gx, gy), dim=-1).reshape(-1, 2)).unsqueeze(0)
        cls = self.cls_token.unsqueeze(0).expand(n, -1, -1)
        room_token, _ = self.cross_attn(cls, tokens, tokens)
        queries = self.ray_queries.unsqueeze(0).expand(n, -1, -1)
        if self.conf.column_queries:
            cols = F.adaptive_avg_pool2d(feat, (1, self.conf.num_rays))[:, :, 0].permute(0, 2, 1)
            queries = queries + self.col_proj(cols)
        ray_tokens, w = self.cross_attn(queries, tokens, tokens)
        ray_logits = self.ray_branch(ray_tokens)
        room_logits = self.room_branch(room_token).squeeze(1)
        return ray_logits, room_logits, w


class RayNet(nn.Module):
    """Depth + semantic ray networks (see the module docstring)."""

    def __init__(self, conf: NetConf | None = None):
        super().__init__()
        from ..config import coerce

        self.conf = coerce(NetConf, conf, "net")
        if self.conf.shared_trunk:
            self.trunk = Trunk(self.conf)
        else:
            self.depth_trunk = Trunk(self.conf)
            self.sem_trunk = Trunk(self.conf)
        self.depth_head = DepthHead(self.conf)
        self.sem_head = SemanticHead(self.conf)
        if self.conf.boundary_head:
            self.floor_head = DepthHead(self.conf, BOUNDARY_BINS)
            self.ceil_head = DepthHead(self.conf, BOUNDARY_BINS)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        if self.conf.shared_trunk:
            fd = fs = self.trunk(x)
        else:
            fd, fs = self.depth_trunk(x), self.sem_trunk(x)
        depth, prob, logits, _ = self.depth_head(fd)
        ray_logits, room_logits, _ = self.sem_head(fs)
        out = {"depth": depth, "depth_prob": prob, "ray_logits": ray_logits, "room_logits": room_logits}
        if self.conf.depth_spread:
            out["depth_b"] = self.depth_head.spread_of(logits)
        if self.conf.boundary_head:
            for name, head in (("floor", self.floor_head), ("ceil", self.ceil_head)):
                ratio, _, blog, _ = head(fd)
                out[f"{name}_ratio"] = ratio
                if self.conf.depth_spread:
                    out[f"{name}_b"] = head.spread_of(blog)
        return out

    @property
    def trunks(self) -> list[Trunk]:
        """The one shared trunk, or the depth and semantic trunks."""
        return [self.trunk] if self.conf.shared_trunk else [self.depth_trunk, self.sem_trunk]

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
