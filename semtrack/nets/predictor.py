"""The learned ray predictor: images -> ``Observation`` (the ``RayPredictor`` interface).

    pred = NetworkPredictor.load()                      # the model shipped in semtrack/models/
    pred = NetworkPredictor.load("runs/small/model.ckpt")
    pred = NetworkPredictor.load("reference:depth.ckpt,semantic.ckpt")   # the paper's weights
    obs = pred.predict(SensorFrame(image=rgb_uint8))    # Observation (40 rays, probabilities)
    obs = pred.predict_image(rgb_uint8); outs = pred.run([img1, img2])  # raw network outputs

Images are (H, W, 3) uint8 RGB (or float in [0, 1]); with the network's aspect ratio they are
resized to its input size (area interpolation) unless they already have it (the reference
networks take 640 x 360 images as they are); other images are cropped or padded to the
network's view (``camera.level_view``, assuming the network's horizontal field of view).
``predict_photo`` takes a photo's own field of view and tilt. A network with a spread head
gives each depth ray a calibrated Laplace scale of its log depth (``Observation.depth_b``).

Probabilities are calibrated: the ray-class and room-type logits are divided by temperatures
fitted on the validation split after training (``train.calibrate``; stored in the
checkpoint). A 4-class network's UNKNOWN probability goes to WALL (the localizer reads no-hit
rays as walls); a room head over Structured3D's 16 types (the reference) is summed into
``ROOM_TYPES`` through ``S3D_ROOM_MAP``.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path

import numpy as np
import torch

from ..localize.sensor import SensorFrame
from ..semantics import NUM_SEMANTIC_CLASSES, ROOM_INDEX, ROOM_TYPES, S3D_ROOM_MAP
from ..types import Observation
from .config import NetConf, NetError

logger = logging.getLogger(__name__)

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
DEFAULT_MODEL = MODELS_DIR / "small.ckpt"


def default_model_path() -> Path:
    """The model semtrack ships (``semtrack/models/small.ckpt``)."""
    if not DEFAULT_MODEL.exists():
        raise NetError(f"no shipped model at {DEFAULT_MODEL}; pass --model PATH (a checkpoint of semtrack train)")
    return DEFAULT_MODEL


class NetworkPredictor:
    """A ``RayPredictor`` over a ``RayNet``.

    :param model: the network (eval mode).
    :param conf: its NetConf.
    :param calibration: ``ray_temperature`` and ``room_temperature`` (1.0 when absent).
    :param room_order: names of the room head's outputs when they are not ``ROOM_TYPES``
        (Structured3D's types for the reference).
    :param source: what was loaded (for messages and JSON).
    :param threads: torch threads for inference (None: leave torch's setting).
    :param optimize: on the CPU, run a frozen TorchScript copy of the network made for each input
        shape on first use (``torch.jit.optimize_for_inference``: batch norm folded into the
        convolutions, which run on oneDNN with pre-packed weights). For a single 160 x 90 image
        eager PyTorch picks its slow reference convolution for the small low-resolution layers;
        the frozen copy takes about 0.7 of the time (``scripts/bench_nets.py``). Outputs agree
        with the eager network to float rounding; where tracing fails it falls back to eager.
    """

    def __init__(
        self,
        model,
        conf: NetConf,
        calibration: dict | None = None,
        room_order=None,
        source: str = "",
        threads: int | None = None,
        device: str = "cpu",
        optimize: bool = True,
    ):
        self.model = model.eval()
        self.optimize = optimize and torch.device(device).type == "cpu"
        self._frozen: dict[tuple[int, ...], torch.nn.Module | None] = {}
        self.conf = conf
        cal = calibration or {}
        self.ray_temperature = float(cal.get("ray_temperature", 1.0))
        self.room_temperature = float(cal.get("room_temperature", 1.0))
        self.calibration = dict(cal)
        #: metres above the floor, when the recording or the user knows it (None: the prior)
        self.camera_height: float | None = None
        self.source = source
        self.device = torch.device(device)
        self.threads = threads
        self._lock = threading.Lock()
        self.room_matrix = _room_matrix(conf.num_room_types, room_order)

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, spec: str | Path | None = None, threads: int | None = None, device: str = "cpu") -> NetworkPredictor:
        """``spec``: a semtrack checkpoint path, ``reference:DEPTH.ckpt,SEMANTIC.ckpt``, or None
        (the shipped model)."""
        if spec is not None and str(spec).startswith("reference:"):
            from .reference import load_reference, parse_reference_spec

            d, s = parse_reference_spec(str(spec))
            model, conf, info = load_reference(d, s, device)
            # eager: the frozen copy's oneDNN arithmetic moves a ResNet-50's outputs by ~1e-4, and
            # these must reproduce the reference code's (../shared/reference-nets) within 1e-4
            return cls(model, conf, None, info["room_order"], str(spec), threads, device, optimize=False)
        from .checkpoint import load_model

        path = default_model_path() if spec is None else Path(spec)
        model, conf, doc = load_model(path, device)
        return cls(model, conf, doc.get("calibration"), None, str(path), threads, device)

    # ------------------------------------------------------------------ inference
    def to_batch(self, images) -> torch.Tensor:
        """(N, 3, h, w) float32 in [0, 1] at the network's input size from a list of images."""
        from .data import to_input

        c = self.conf
        out = []
        for k, img in enumerate(images):
            a = np.asarray(img)
            if a.ndim != 3 or a.shape[2] != 3:
                raise NetError(f"image {k}: expected an (H, W, 3) RGB image, got shape {a.shape}")
            h, w = a.shape[:2]
            if abs(w / h - c.input_width / c.input_height) > 0.02 * c.input_width / c.input_height:
                from .camera import level_view

                if a.dtype != np.uint8:
                    a = (np.clip(a.astype(np.float32), 0, 1) * 255 + 0.5).astype(np.uint8)
                a, notes = level_view(a, c)  # another aspect: cropped or padded to the network's view
                logger.info("image %d (%dx%d): %s", k, w, h, "; ".join(notes))
            if a.dtype != np.uint8:
                if not np.issubdtype(a.dtype, np.floating):
                    raise NetError(f"image {k}: expected uint8 or float in [0, 1], got {a.dtype}")
                a = np.clip(a.astype(np.float32), 0, 1)
                if (w, h) != (c.input_width, c.input_height):
                    import cv2

                    a = cv2.resize(a, (c.input_width, c.input_height), interpolation=cv2.INTER_AREA)
                out.append(torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1))))
            else:
                a = to_input(a, c)
                out.append(torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1))).float().div_(255.0))
        if not out:
            raise NetError("no images")
        return torch.stack(out)

    @torch.no_grad()
    def run(self, images) -> dict[str, np.ndarray]:
        """Raw outputs for a list of images: ``depth`` (N, R), ``depth_prob`` (N, R, B),
        ``ray_logits`` (N, R, C), ``room_logits`` (N, T); a network's spreads calibrated and its
        boundary heads' depth fused in (``model.calibrated_depth``, at ``camera_height``)."""
        x = self.to_batch(images).to(self.device)
        with self._lock:
            old = torch.get_num_threads()
            if self.threads:
                torch.set_num_threads(self.threads)
            try:
                out = self.forward(x)
            finally:
                if self.threads:
                    torch.set_num_threads(old)
        if "depth_b" in out or "floor_ratio" in out:
            from .model import calibrated_depth

            h = None if self.camera_height is None else torch.tensor(float(self.camera_height))
            out = calibrated_depth(out, self.calibration, h)
        return {k: v.float().cpu().numpy() for k, v in out.items()}

    @torch.no_grad()
    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """The network on a batch (``to_batch``): the frozen copy for its shape (see ``optimize``)."""
        if not self.optimize:
            return self.model(x)
        key = tuple(x.shape)
        if key not in self._frozen:
            self._frozen[key] = _freeze(self.model, x)
        frozen = self._frozen[key]
        return self.model(x) if frozen is None else frozen(x)

    def observations(self, out: dict[str, np.ndarray]) -> list[Observation]:
        """Calibrated observations from raw outputs (``run``)."""
        ray = _softmax(out["ray_logits"].astype(np.float64) / self.ray_temperature)
        if ray.shape[-1] > NUM_SEMANTIC_CLASSES:  # UNKNOWN (no hit) is read as WALL
            ray = np.concatenate([ray[..., :1] + ray[..., 3:].sum(-1, keepdims=True), ray[..., 1:3]], axis=-1)
        room = _softmax(out["room_logits"].astype(np.float64) / self.room_temperature) @ self.room_matrix
        depth = np.maximum(out["depth"].astype(np.float64), 0.0)
        spread = np.maximum(out["depth_b"].astype(np.float64), 1e-6) if "depth_b" in out else None
        return [
            Observation(
                depth[i],
                ray[i] / ray[i].sum(-1, keepdims=True),
                room[i] / room[i].sum(),
                self.conf.hfov_deg,
                None if spread is None else spread[i],
            )
            for i in range(depth.shape[0])
        ]

    def predict_photo(
        self, image, hfov_deg: float | None = None, pitch_deg: float = 0.0, roll_deg: float = 0.0
    ) -> tuple[Observation, list[str]]:
        """A photo of any size and field of view (``camera.level_view``: warped to the network's
        level view, tilt removed): its Observation and what was done to the photo."""
        from .camera import level_view

        view, notes = level_view(np.asarray(image), self.conf, hfov_deg, pitch_deg, roll_deg)
        return self.predict_image(view), notes

    def predict_many(self, images) -> list[Observation]:
        return self.observations(self.run(images))

    def predict_image(self, image) -> Observation:
        return self.predict_many([image])[0]

    def predict(self, frame: SensorFrame) -> Observation:
        """``RayPredictor.predict``: the frame's image -> Observation."""
        if frame.image is None:
            from ..errors import ObservationError

            raise ObservationError("NetworkPredictor.predict: the frame has no image")
        return self.predict_image(frame.image)

    def describe(self) -> dict:
        from ..config import to_dict

        return {
            "source": self.source,
            "net": to_dict(self.conf),
            "ray_temperature": self.ray_temperature,
            "room_temperature": self.room_temperature,
            **{k: v for k, v in self.calibration.items() if k.endswith("_spread_scale")},
            "parameters": sum(p.numel() for p in self.model.parameters()),
        }


def _freeze(model: torch.nn.Module, x: torch.Tensor) -> torch.nn.Module | None:
    """A frozen, inference-optimised TorchScript trace of ``model`` at ``x``'s shape, checked
    against the eager model on ``x``; None where tracing, the frozen run or the check fails (the
    caller then runs the eager model: some shapes have no oneDNN kernel, e.g. an adaptive
    pooling whose input is not a multiple of its output)."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # trace-time constants (shapes) are right for one shape
            traced = torch.jit.trace(model, x, strict=False, check_trace=False)
            frozen = torch.jit.optimize_for_inference(torch.jit.freeze(traced.eval()))
            got, want = frozen(x), model(x)
        bad = [k for k in want if not torch.allclose(got[k], want[k], rtol=1e-3, atol=1e-4)]
        if bad:
            raise NetError(f"the frozen network's {', '.join(bad)} differ from the eager network's")
        return frozen
    except Exception as exc:  # noqa: BLE001 - any failure means: run eager
        logger.debug("input %s: no frozen network (%s); running it eagerly", tuple(x.shape), exc)
        return None


def read_image(path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 RGB."""
    import cv2

    p = Path(path)
    if not p.exists():
        raise NetError(f"image {p}: no such file")
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise NetError(f"image {p}: cannot decode it (not an image file?)")
    return np.ascontiguousarray(img[..., ::-1])


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _room_matrix(n: int, order) -> np.ndarray:
    """(n, len(ROOM_TYPES)) 0/1 matrix summing the head's outputs into ROOM_TYPES."""
    m = np.zeros((n, len(ROOM_TYPES)))
    if order is None:
        if n != len(ROOM_TYPES):
            raise NetError(
                f"room head has {n} outputs; semtrack's ROOM_TYPES has {len(ROOM_TYPES)} (give the head's room order)"
            )
        return np.eye(n)
    if len(order) != n:
        raise NetError(f"room order names {len(order)} types for a head of {n} outputs")
    for i, name in enumerate(order):
        target = S3D_ROOM_MAP.get(name, name)
        m[i, ROOM_INDEX.get(target, ROOM_INDEX["other"])] = 1.0
    return m
