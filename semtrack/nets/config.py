"""Settings of the ray networks (``NetConf``) and of their training (``TrainConf``).

Both are frozen dataclasses; build them from mappings with ``semtrack.config.coerce`` (unknown
keys raise, naming the key). A checkpoint stores both as plain dicts, so reloading a model never
silently drops a setting (the reference checkpoints store none: ``reference.py`` supplies them).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import invalid
from ..errors import SemtrackError
from ..semantics import NUM_SEMANTIC_CLASSES, ROOM_TYPES
from ..types import DEFAULT_FOV_DEG, DEFAULT_NUM_RAYS

BACKBONES = ("small", "resnet50", "efficientnet_lite0", "mobilenet_v2")
NORMS = ("batch", "group")


class NetError(SemtrackError):
    """A network, checkpoint or image the networks cannot use (the message says what is wrong)."""


@dataclass(frozen=True)
class NetConf:
    """The depth-ray and semantic-ray networks (one model: ``model.RayNet``).

    :param backbone: ``small`` (the CPU model semtrack ships), ``resnet50`` (the paper's,
        dilated layer4, output stride 16), or a pretrained mobile encoder with a top-down path
        to stride 4 (``efficientnet_lite0``, ``mobilenet_v2``: ``encoders.PyramidEncoder``;
        ``semtrack train`` starts them from their packages' ImageNet weights).
    :param input_width: the image width the network sees, pixels (images are resized to it).
    :param input_height: the image height the network sees.
    :param hfov_deg: horizontal field of view the network was trained for, degrees.
    :param num_rays: rays per image (one per feature column after pooling).
    :param shared_trunk: one backbone for both heads (faster) instead of one per head (the
        reference's two networks).
    :param small_width: channel width multiplier of the small backbone (1.0 = 24/48/96/128).
    :param norm: normalisation layers of the small backbone and the necks: ``batch`` or
        ``group`` (GroupNorm: identical results however a batch is split across processes).
    :param feat_channels: channels of the features the heads read (the paper's 128).
    :param neck_kernel: kernel of the ConvBnReLU neck from the backbone to ``feat_channels``
        (the reference: 3).
    :param depth_bins: number of depth bins (128), spaced uniformly in ``d ** depth_hyp``.
    :param d_min: nearest bin, metres.
    :param d_max: farthest bin, metres.
    :param depth_hyp: the bins' spacing exponent (-0.2: inverse-like spacing).
    :param pos_channels: channels of each positional encoding of the depth head (32).
    :param sem_dim: token width of the semantic head (48).
    :param num_ray_classes: classes of the ray head: 3 (wall, window, door; UNKNOWN rays are
        trained as wall, as the localizer reads them) or 4 (the reference's, with UNKNOWN).
    :param num_room_types: outputs of the room head (``len(ROOM_TYPES)``; the reference: 16).
    :param column_queries: semantic ray queries = learned query + the projected mean of their
        image column (semtrack's addition: rays are tied to columns as in the depth head); off
        in the reference.
    :param depth_spread: a per-ray spread head: each depth ray also gets the scale b of a
        Laplace distribution of its log depth (output ``depth_b``), trained by its negative
        log-likelihood and calibrated on the validation split (``calibration.depth_spread_scale``).
    :param boundary_head: two more per-column heads, as the depth head, for the floor-wall and
        the ceiling-wall boundaries of the unfurnished room: each ray's depth in units of the
        camera height (``floor_ratio`` = d / h, the cotangent of the floor boundary's angle below
        the horizon) and of the camera's distance to the ceiling (``ceil_ratio`` = d / (H - h)).
        With a known camera height they give metric depth by geometry (``predictor``), which a
        new camera height or lens does not move, fused with the learned depth by their spreads.
    :param reference_quirks: reproduce the reference code's arithmetic: depth attention divided
        by D^2 instead of sqrt(D), and the depth head's 2-d positional encodings paired with
        the wrong cells (``meshgrid(x, y)`` flattened against row-major features). Only for
        loading the published checkpoints; semtrack's own networks use the correct forms.
    """

    backbone: str = "small"
    input_width: int = 160
    input_height: int = 90
    hfov_deg: float = DEFAULT_FOV_DEG
    num_rays: int = DEFAULT_NUM_RAYS
    shared_trunk: bool = True
    small_width: float = 1.0
    norm: str = "batch"
    feat_channels: int = 128
    neck_kernel: int = 1
    depth_bins: int = 128
    d_min: float = 0.1
    d_max: float = 15.0
    depth_hyp: float = -0.2
    pos_channels: int = 32
    sem_dim: int = 48
    num_ray_classes: int = NUM_SEMANTIC_CLASSES
    num_room_types: int = len(ROOM_TYPES)
    column_queries: bool = True
    depth_spread: bool = False
    boundary_head: bool = False
    reference_quirks: bool = False

    def __post_init__(self):
        if self.backbone not in BACKBONES:
            raise invalid(self, "backbone", f"expected one of {', '.join(BACKBONES)}, got {self.backbone!r}")
        if self.norm not in NORMS:
            raise invalid(self, "norm", f"expected one of {', '.join(NORMS)}, got {self.norm!r}")
        for key in ("input_width", "input_height"):
            if not 16 <= getattr(self, key) <= 4096:
                raise invalid(self, key, f"must be in 16..4096 pixels, got {getattr(self, key)}")
        if not 10.0 <= self.hfov_deg <= 140.0:
            raise invalid(self, "hfov_deg", f"must be in [10, 140] degrees, got {self.hfov_deg}")
        if self.num_rays < 2:
            raise invalid(self, "num_rays", f"must be at least 2, got {self.num_rays}")
        if not 0 < self.d_min < self.d_max:
            raise invalid(self, "d_min", f"need 0 < d_min < d_max, got {self.d_min}, {self.d_max}")
        if self.num_ray_classes not in (3, 4):
            raise invalid(self, "num_ray_classes", f"must be 3 or 4, got {self.num_ray_classes}")
        if self.num_room_types < 1:
            raise invalid(self, "num_room_types", f"must be at least 1, got {self.num_room_types}")
        if self.neck_kernel not in (1, 3):
            raise invalid(self, "neck_kernel", f"must be 1 or 3, got {self.neck_kernel}")
        if not 0.25 <= self.small_width <= 4.0:
            raise invalid(self, "small_width", f"must be in [0.25, 4], got {self.small_width}")


@dataclass(frozen=True)
class TrainConf:
    """How ``semtrack train`` trains a ``NetConf`` model.

    :param epochs: passes over the training split.
    :param batch_size: images per step (per process under DDP).
    :param lr: Adam learning rate (the paper's 1e-3).
    :param weight_decay: Adam weight decay.
    :param lr_schedule: ``cosine`` (to ``lr_min_factor * lr`` over the run) or ``constant``.
    :param lr_min_factor: final learning rate relative to ``lr`` (cosine).
    :param warmup_steps: linear warm-up steps.
    :param seed: seed of initialisation, shuffling and augmentation.
    :param workers: DataLoader worker processes (0: load in the training process).
    :param threads: torch threads of each training process (0: torch's default).
    :param shape_loss_weight: weight of the depth shape term ``1 - cos(d_pred, d_true)`` (the
        reference's 20).
    :param log_depth_weight: weight of an L1 term on log depth (relative error; semtrack's
        addition to L1 in metres).
    :param room_loss_weight: weight of the room-type cross-entropy.
    :param spread_loss_weight: weight of the Laplace negative log-likelihood of log depth that
        trains the spread head (``NetConf.depth_spread``; the depth itself is not moved by it).
    :param ray_class_weights: per-class weights of the ray cross-entropy (wall, window, door
        [, unknown]); empty = unweighted.
    :param boundary_loss_weight: weight of the boundary heads' L1 of log ratio (``NetConf.boundary_head``).
    :param freeze_encoder_levels: stride levels of a pretrained mobile encoder kept as loaded
        (weights and batch-norm statistics): 1 freezes the stem and the blocks to stride 4, 2 to
        stride 8 (ImageNet's low-level filters kept: faster steps, less to overfit to renders).
    :param flip: probability of a horizontal flip (image mirrored, ray order reversed).
    :param virtual_tilt: probability of the virtual roll-pitch augmentation (the image warped
        by the homography of a camera rotation; the gravity-aligned rays do not change).
    :param tilt_pitch_deg: largest added pitch, degrees (uniform).
    :param tilt_roll_deg: largest added roll, degrees (uniform).
    :param photometric: probability of the photometric augmentation (brightness, contrast,
        saturation, per-channel gain, gamma, noise, greyscale).
    :param val_every: validate every this many epochs (and after the last).
    :param max_val_views: validate on at most this many views (0: all).
    :param log_every: steps between lines of the step log.
    :param max_steps_per_epoch: stop an epoch after this many steps (0: the whole split).
    """

    epochs: int = 30
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    lr_schedule: str = "cosine"
    lr_min_factor: float = 0.05
    warmup_steps: int = 100
    seed: int = 0
    workers: int = 1
    threads: int = 0
    shape_loss_weight: float = 20.0
    log_depth_weight: float = 1.0
    room_loss_weight: float = 1.0
    spread_loss_weight: float = 1.0
    boundary_loss_weight: float = 1.0
    freeze_encoder_levels: int = 0
    ray_class_weights: tuple[float, ...] = ()
    flip: float = 0.5
    virtual_tilt: float = 0.5
    tilt_pitch_deg: float = 6.0
    tilt_roll_deg: float = 4.0
    photometric: float = 0.8
    val_every: int = 1
    max_val_views: int = 0
    log_every: int = 50
    max_steps_per_epoch: int = 0

    def __post_init__(self):
        for key in ("epochs", "batch_size", "val_every", "log_every"):
            if getattr(self, key) < 1:
                raise invalid(self, key, f"must be at least 1, got {getattr(self, key)}")
        if not self.lr > 0:
            raise invalid(self, "lr", f"must be positive, got {self.lr}")
        if self.lr_schedule not in ("cosine", "constant"):
            raise invalid(self, "lr_schedule", f"expected cosine or constant, got {self.lr_schedule!r}")
        for key in ("flip", "virtual_tilt", "photometric"):
            v = getattr(self, key)
            if not 0.0 <= v <= 1.0:
                raise invalid(self, key, f"must be a probability in [0, 1], got {v}")
        if self.ray_class_weights and len(self.ray_class_weights) not in (3, 4):
            raise invalid(self, "ray_class_weights", f"expected 3 or 4 weights, got {list(self.ray_class_weights)}")
        if not 0 <= self.freeze_encoder_levels <= 4:
            raise invalid(self, "freeze_encoder_levels", f"must be in 0..4, got {self.freeze_encoder_levels}")
        if self.workers < 0 or self.threads < 0:
            raise invalid(self, "workers", "workers and threads must be >= 0")
