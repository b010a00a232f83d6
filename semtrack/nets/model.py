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
metres, ``depth_prob`` (N, R, B), ``ray_logits`` (N, R, C), ``room_logits`` (N, T).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import NetConf
from .layers import Branch, ConvNormReLU, CrossAttention, SmallBackbone, attention
from .resnet import resnet50

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def depth_bins(conf: NetConf, device=None) -> torch.Tensor:
    """The B bin centres, metres: ``linspace(d_min ** h, d_max ** h, B) ** (1 / h)``."""
    h = conf.depth_hyp
    return torch.linspace(conf.d_min**h, conf.d_max**h, conf.depth_bins, device=device) ** (1 / h)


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
        else:
            self.backbone = SmallBackbone(conf.small_width, conf.norm)
            norm = conf.norm
        cin = int(self.backbone.out_channels)
        self.neck = ConvNormReLU(cin, conf.feat_channels, conf.neck_kernel, norm=norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.neck(self.backbone((x - self.mean) / self.std))


class DepthHead(nn.Module):
    """Per-column queries attending to all cells; depth as the expectation over bins."""

    def __init__(self, conf: NetConf):
        super().__init__()
        c, p = conf.feat_channels, conf.pos_channels
        self.conf = conf
        self.pos_mlp_2d = nn.Sequential(nn.Linear(2, p), nn.Tanh(), nn.Linear(p, p), nn.Tanh())
        self.pos_mlp_1d = nn.Sequential(nn.Linear(1, p), nn.Tanh(), nn.Linear(p, p), nn.Tanh())
        self.q_proj = nn.Linear(c + p, conf.depth_bins, bias=False)
        self.k_proj = nn.Linear(c + p, conf.depth_bins, bias=False)
        self.v_proj = nn.Linear(c + p, conf.depth_bins, bias=False)
        self.bins: torch.Tensor
        self.register_buffer("bins", depth_bins(conf), persistent=False)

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

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        if self.conf.shared_trunk:
            fd = fs = self.trunk(x)
        else:
            fd, fs = self.depth_trunk(x), self.sem_trunk(x)
        depth, prob, _, _ = self.depth_head(fd)
        ray_logits, room_logits, _ = self.sem_head(fs)
        return {"depth": depth, "depth_prob": prob, "ray_logits": ray_logits, "room_logits": room_logits}

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
