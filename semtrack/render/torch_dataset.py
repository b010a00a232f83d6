"""A torch ``IterableDataset`` streaming the shards of a rendered dataset, split-aware.

Shards are divided among ``DataLoader`` workers (worker w of n reads shards w, w + n, ...), so
every view is read once per epoch whatever the number of workers. With ``shuffle=True`` the
order of shards and of views inside each shard is permuted per epoch from ``seed`` (call
``set_epoch`` between epochs); with ``shuffle=False`` the order is the manifest's.

Each item is a dict of tensors: ``image`` (3, H, W) float32 in [0, 1], ``depth`` (40,) metres,
``classes`` (40,) int64 (RayClass ids; UNKNOWN = 3), ``room`` () int64 (ROOM_TYPES index),
``occluded`` (40,) int64, ``pose`` (3,), ``camera`` (4,) (height, pitch, roll, ceiling),
``intrinsics`` (6,) (fx, fy, cx, cy, W, H).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from .dataset import PathArg, decode_jpeg, load_shard, read_manifest, split_shards


class RenderedViews(IterableDataset[dict[str, torch.Tensor]]):
    """The views of one split of a dataset made by ``semtrack dataset make``.

    :param root: dataset folder.
    :param split: "train", "val", "test" or "all".
    :param shuffle: permute shards and views per epoch.
    :param seed: seed of the permutations.
    """

    def __init__(self, root: PathArg, split: str = "train", shuffle: bool = False, seed: int = 0) -> None:
        self.root = root
        self.split = split
        self.shards = split_shards(root, split)
        self.views_per_home = int(read_manifest(root)["views_per_home"])
        self.shuffle = shuffle
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.shards) * self.views_per_home

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        info = get_worker_info()
        wid, nw = (info.id, info.num_workers) if info is not None else (0, 1)
        order = np.arange(len(self.shards))
        rng = np.random.default_rng([self.seed, self.epoch])
        if self.shuffle:
            order = rng.permutation(order)
        for si in order[wid::nw]:
            shard = load_shard(self.shards[si])
            n = shard["depth"].shape[0]
            idx = np.random.default_rng([self.seed, self.epoch, int(si)]).permutation(n) if self.shuffle else range(n)
            for i in idx:
                img = decode_jpeg(shard, int(i))
                yield {
                    "image": torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))).float().div_(255.0),
                    "depth": torch.from_numpy(shard["depth"][i].astype(np.float32)),
                    "classes": torch.from_numpy(shard["classes"][i].astype(np.int64)),
                    "room": torch.tensor(int(shard["room"][i]), dtype=torch.int64),
                    "occluded": torch.from_numpy(shard["occluded"][i].astype(np.int64)),
                    "pose": torch.from_numpy(shard["pose"][i].astype(np.float32)),
                    "camera": torch.from_numpy(shard["camera"][i].astype(np.float32)),
                    "intrinsics": torch.from_numpy(shard["intrinsics"].astype(np.float32)),
                }
