"""Training data for the ray networks: the shards of ``semtrack dataset make`` (``ShardViews``)
or views rendered on the fly (``RenderedOnTheFly``), and the augmentations.

Items are dicts: ``image`` (3, h, w) uint8 at the network's input size, ``depth`` (R,) float32
metres, ``classes`` (R,) int64 (UNKNOWN folded into WALL for 3-class networks), ``room`` ()
int64, ``index`` () int64. Geometric augmentations run per item from a generator seeded by
(seed, epoch, index), so an epoch is the same whatever the number of workers or processes:

* horizontal flip: the image mirrored and the ray order reversed (ray angles are symmetric);
* virtual roll-pitch (the paper's, after F3Loc): the image warped by the homography
  ``K R K^-1`` of a small camera rotation about its centre; the rays, defined in the
  gravity-aligned frame, keep their labels.

The photometric augmentation (``photometric``) runs on whole batches in the training process.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, IterableDataset, get_worker_info

from ..semantics import RayClass
from .config import NetConf, NetError, TrainConf


def manifest_hash(root) -> str:
    """sha256 (16 hex digits) of a dataset's manifest.json: what a checkpoint was trained on."""
    return hashlib.sha256((Path(root) / "manifest.json").read_bytes()).hexdigest()[:16]


def check_camera(conf: NetConf, width: int, height: int, hfov_deg: float, what: str) -> None:
    """Images of ``what`` must have the network's field of view and aspect ratio."""
    if abs(hfov_deg - conf.hfov_deg) > 0.5:
        raise NetError(f"{what}: horizontal field of view {hfov_deg:.1f} deg, the network expects {conf.hfov_deg:.1f}")
    if abs(width / height - conf.input_width / conf.input_height) > 0.02 * conf.input_width / conf.input_height:
        raise NetError(
            f"{what}: image size {width}x{height} has another aspect ratio than the network's "
            f"{conf.input_width}x{conf.input_height}"
        )


def to_input(image: np.ndarray, conf: NetConf) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image resized to the network's input size (area interpolation)."""
    import cv2

    h, w = image.shape[:2]
    if (w, h) == (conf.input_width, conf.input_height):
        return np.ascontiguousarray(image)
    interp = cv2.INTER_AREA if w > conf.input_width else cv2.INTER_LINEAR
    return cv2.resize(image, (conf.input_width, conf.input_height), interpolation=interp)


def pinhole_matrix(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """K of a pinhole camera with square pixels and the principal point at the image centre
    (OpenCV convention: pixel centres at integers, cx = (W - 1) / 2)."""
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])


def tilt_homography(width: int, height: int, hfov_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """Pixel homography ``K R K^-1`` of a camera rotated by pitch (positive looks up) and roll
    (positive: right side down), as ``render.rotation`` defines them."""
    from ..render.renderer import rotation

    K = pinhole_matrix(width, height, hfov_deg)
    # a pixel of the new camera looks along R @ K^-1 p in the old camera's frame
    return K @ rotation(pitch_deg, roll_deg) @ np.linalg.inv(K)


def augment_geometry(
    img: np.ndarray, depth: np.ndarray, classes: np.ndarray, rng: np.random.Generator, tc: TrainConf, hfov_deg: float
):
    """Flip and virtual roll-pitch of one item (see the module docstring)."""
    import cv2

    if rng.random() < tc.flip:
        img, depth, classes = img[:, ::-1], depth[::-1], classes[::-1]
    if rng.random() < tc.virtual_tilt:
        h, w = img.shape[:2]
        H = tilt_homography(
            w,
            h,
            hfov_deg,
            rng.uniform(-tc.tilt_pitch_deg, tc.tilt_pitch_deg),
            rng.uniform(-tc.tilt_roll_deg, tc.tilt_roll_deg),
        )
        img = cv2.warpPerspective(
            np.ascontiguousarray(img),
            H,
            (w, h),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REFLECT_101,
        )
    return np.ascontiguousarray(img), np.ascontiguousarray(depth), np.ascontiguousarray(classes)


def photometric(images: torch.Tensor, p: float, generator: torch.Generator) -> torch.Tensor:
    """Batch photometric augmentation of (N, 3, h, w) float images in [0, 1]: exposure, contrast,
    saturation, per-channel gain, gamma, Gaussian noise, a few greyscale images; each image
    with probability ``p``."""
    n = images.shape[0]
    if p <= 0 or n == 0:
        return images

    def u(lo, hi, *shape):
        return lo + (hi - lo) * torch.rand((n, *shape), generator=generator)

    on = (torch.rand(n, generator=generator) < p).float().view(n, 1, 1, 1)
    x = images
    gain = torch.exp(u(-0.45, 0.45, 1, 1, 1)) * torch.exp(u(-0.1, 0.1, 3, 1, 1))
    x = x * gain
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * u(0.7, 1.3, 1, 1, 1) + mean
    grey = x.mean(dim=1, keepdim=True)
    sat = u(0.5, 1.4, 1, 1, 1) * (torch.rand(n, 1, 1, 1, generator=generator) > 0.05).float()
    x = grey + (x - grey) * sat
    x = x.clamp(0, 1) ** torch.exp(u(-0.3, 0.3, 1, 1, 1))
    x = x + u(0.0, 0.03, 1, 1, 1) * torch.randn(x.shape, generator=generator)
    return (on * x.clamp(0, 1) + (1 - on) * images).contiguous()


def fold_classes(classes: np.ndarray, num_classes: int) -> np.ndarray:
    c = classes.astype(np.int64)
    if num_classes == 3:
        c = np.where(c == int(RayClass.UNKNOWN), int(RayClass.WALL), c)
    return c


class ShardViews(Dataset):
    """One split of a dataset folder made by ``semtrack dataset make``, held in memory as JPEG
    bytes (a 10,000-view dataset of 320 x 180 renders is ~60 MB) and decoded per item.

    :param train: apply the geometric augmentations of ``tc``.
    :param limit: keep only the first this many views (0: all).
    """

    def __init__(
        self, root, split: str, conf: NetConf, tc: TrainConf | None = None, train: bool = False, limit: int = 0
    ):
        from ..render.dataset import load_shard, read_manifest, split_shards

        doc = read_manifest(root)
        cam = doc["camera"]
        check_camera(conf, int(cam["width"]), int(cam["height"]), float(cam["hfov_deg"]), f"dataset {root}")
        self.root, self.split, self.conf, self.tc, self.train = str(root), split, conf, tc or TrainConf(), train
        self.camera = cam
        self.epoch = 0
        blobs, depth, classes, room, homes, heights = [], [], [], [], [], []
        for path in split_shards(root, split):
            s = load_shard(path)
            o = s["offsets"]
            blobs += [s["jpeg"][o[i] : o[i + 1]].copy() for i in range(len(o) - 1)]
            depth.append(s["depth"])
            classes.append(s["classes"])
            room.append(s["room"])
            heights.append(s["camera"][:, [0, 3]])  # camera height, ceiling height (m)
            homes.append(np.full(len(o) - 1, int(s["home"][0])))
        if not blobs:
            raise NetError(f"dataset {root}: no shards in split {split!r}")
        if limit:
            blobs = blobs[:limit]
        n = len(blobs)
        self.blobs = blobs
        self.depth = np.concatenate(depth)[:n].astype(np.float32)
        if self.depth.shape[1] != conf.num_rays:
            raise NetError(f"dataset {root}: {self.depth.shape[1]} rays per view, the network predicts {conf.num_rays}")
        self.classes = fold_classes(np.concatenate(classes)[:n], conf.num_ray_classes)
        self.room = np.concatenate(room)[:n].astype(np.int64)
        self.homes = np.concatenate(homes)[:n]
        self.heights = np.concatenate(heights)[:n].astype(np.float32)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.blobs)

    def __getitem__(self, i: int) -> dict:
        import cv2

        raw = cv2.imdecode(self.blobs[i], cv2.IMREAD_COLOR)
        if raw is None:
            raise NetError(f"dataset {self.root}: view {i} is not a decodable JPEG")
        img = raw[..., ::-1]
        img = to_input(img, self.conf)
        depth, classes = self.depth[i], self.classes[i]
        if self.train:
            rng = np.random.default_rng([self.tc.seed, self.epoch, int(i)])
            img, depth, classes = augment_geometry(img, depth, classes, rng, self.tc, self.conf.hfov_deg)
        return {
            "image": torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
            "depth": torch.from_numpy(np.array(depth, np.float32)),
            "classes": torch.from_numpy(np.array(classes)),
            "room": torch.tensor(int(self.room[i])),
            "heights": torch.from_numpy(self.heights[i]),
            "index": torch.tensor(int(i)),
        }


class RenderedOnTheFly(IterableDataset):
    """Views rendered while training: generated homes of one split (seeds ``seed * 1000003 + k``,
    k < ``homes``, split as ``semtrack dataset make`` splits them), ``views`` per home per epoch,
    new views every epoch. Homes are divided among processes and DataLoader workers; training
    views are shuffled across ``mix_homes`` homes (a batch is not one home's).
    """

    def __init__(
        self,
        split: str,
        conf: NetConf,
        tc: TrainConf | None = None,
        train: bool = False,
        homes: int = 100,
        views: int = 20,
        seed: int = 0,
        render_conf=None,
        rank: int = 0,
        world: int = 1,
        mix_homes: int = 8,
    ):
        from ..config import coerce
        from ..render.config import RenderConf
        from ..render.dataset import HOME_STRIDE, split_of

        self.rc = coerce(RenderConf, render_conf, "render")
        cam = self.rc.camera
        check_camera(conf, cam.width, cam.height, cam.hfov_deg, "render.camera")
        self.conf, self.tc, self.train, self.views = conf, tc or TrainConf(), train, views
        self.seeds = [seed * HOME_STRIDE + k for k in range(homes) if split_of(str(seed * HOME_STRIDE + k)) == split]
        if not self.seeds:
            raise NetError(f"no generated home of {homes} falls in split {split!r}; use more homes")
        self.rank, self.world, self.epoch, self.mix_homes = rank, world, 0, mix_homes
        self.camera = cam.intrinsics

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.seeds[self.rank :: self.world]) * self.views

    def __iter__(self):
        from ..render import Renderer

        info = get_worker_info()
        wid, nw = (info.id, info.num_workers) if info is not None else (0, 1)
        renderer = Renderer(self.rc)
        yield from self._mixed(self._views(renderer, wid, nw))

    def _mixed(self, views):
        """Training views through a shuffle buffer of ``mix_homes`` homes' views, so that a batch
        mixes homes (batch-norm statistics of one home are not a batch's); others in order."""
        if not self.train or self.mix_homes <= 1:
            yield from views
            return
        rng = np.random.default_rng([self.epoch, self.rank, 0x5B])
        buf: list = []
        for item in views:
            buf.append(item)
            if len(buf) >= self.mix_homes * self.views:
                yield buf.pop(int(rng.integers(len(buf))))
        rng.shuffle(buf)
        yield from buf

    def _views(self, renderer, wid: int, nw: int):
        from ..floorplan.generator import generate_house
        from ..render import build_scene
        from ..render.views import ViewSampler
        from ..semantics import ROOM_INDEX

        seeds = self.seeds[self.rank :: self.world]
        if self.train:  # each epoch starts elsewhere in the homes (a short epoch meets new ones)
            start = int(self.epoch * 0.6180339887 * len(seeds)) % len(seeds)
            seeds = seeds[start:] + seeds[:start]
        for k, s in enumerate(seeds):
            if k % nw != wid:
                continue
            scene = build_scene(generate_house(s), s, self.rc)
            sampler = ViewSampler(scene)
            rng = np.random.default_rng([s, self.epoch if self.train else 0, 0xF1])
            for v in range(self.views):
                view, _ = sampler.sample(rng)
                sample = renderer.render(scene, view, seed=int(rng.integers(2**31)), jpeg=False)
                img = to_input(sample.image, self.conf)
                depth = sample.depth.astype(np.float32)
                classes = fold_classes(sample.classes, self.conf.num_ray_classes)
                if self.train:
                    img, depth, classes = augment_geometry(img, depth, classes, rng, self.tc, self.conf.hfov_deg)
                yield {
                    "image": torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))),
                    "depth": torch.from_numpy(np.array(depth, np.float32)),
                    "classes": torch.from_numpy(np.array(classes)),
                    "room": torch.tensor(ROOM_INDEX[sample.room_type]),
                    "heights": torch.tensor((view.height, scene.ceiling), dtype=torch.float32),
                    "index": torch.tensor(k * self.views + v),
                }
