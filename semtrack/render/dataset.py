"""Image datasets rendered from floorplans: one shard per home, a manifest, a split by home.

Layout of a dataset folder::

    manifest.json        settings, versions, seeds, camera, and every home with its split
    shard-00000.npz      the views of home 0 (written atomically: a shard exists only complete)
    ...

A shard holds ``N`` views: ``jpeg`` (all JPEG files concatenated, uint8) with ``offsets``
(N + 1), ``depth`` (N, 40) float32 metres and ``classes`` (N, 40) int8 (the ground-truth rays,
ray 0 = leftmost column), ``occluded`` (N, 40) int8, ``room`` (N,) int16 (index in
``ROOM_TYPES``), ``pose`` (N, 3) x, y, yaw, ``camera`` (N, 4) height m, pitch deg, roll deg,
ceiling m, ``strategy`` (N,) int8 (index in ``views.STRATEGIES``), ``intrinsics`` (fx, fy, cx,
cy, W, H), optionally ``depth_map`` (N, H, W) float16 and ``class_map`` (N, H, W) int8.

The split is fixed by home and depends only on the home's seed (generated homes) or its plan's
content hash (given plans): 80 % train, 10 % val, 10 % test. Adding homes never moves one.
Making is resumable: run the same command again and finished shards are kept.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict, cast

import numpy as np

from ..errors import SemtrackError
from ..provenance import file_sha256
from ..semantics import ROOM_INDEX, ROOM_TYPES

if TYPE_CHECKING:
    from .config import CameraIntrinsics, RenderConf

logger = logging.getLogger(__name__)
FORMAT = "semtrack.render.dataset"
VERSION = 1
SPLITS = ("train", "val", "test")
#: Seed of generated home k: base_seed * HOME_STRIDE + k.
HOME_STRIDE = 1000003


class DatasetError(SemtrackError):
    """A dataset folder is missing, damaged or was made with other settings."""


class _HomeRequired(TypedDict):
    index: int
    seed: int
    name: str
    plan: str | None
    split: str
    shard: str


class HomeEntry(_HomeRequired, total=False):
    """One home of ``manifest.json``; ``plan_hash`` for given plans only."""

    plan_hash: str


class _ManifestRequired(TypedDict):
    format: str
    version: int
    renderer_version: int
    generator: str
    generator_source_hash: str
    seed: int
    views_per_home: int
    depth_maps: bool
    camera: CameraIntrinsics
    render: dict[str, object]
    split_rule: str
    home_seed_rule: str
    homes: list[HomeEntry]
    complete: bool


class Manifest(_ManifestRequired, total=False):
    """``manifest.json``; ``views`` (per split) once the dataset is complete."""

    views: dict[str, int]


#: A dataset's path as the functions here take it.
PathArg = str | os.PathLike[str]
#: The work of one worker: dataset folder, home, views, settings, depth maps.
_Job = tuple[str, HomeEntry, int, "RenderConf", bool]


def split_of(key: str) -> str:
    """The split of a home named by ``key`` (its seed as text, or its plan hash): 8/1/1."""
    h = int(hashlib.sha256(key.encode()).hexdigest()[:8], 16) % 10
    return "train" if h < 8 else "val" if h == 8 else "test"


def _shard_name(index: int) -> str:
    return f"shard-{index:05d}.npz"


def _homes(homes: int | None, plans: Sequence[PathArg] | None, seed: int) -> list[HomeEntry]:
    if plans:
        from ..floorplan.io import load_floorplan

        out: list[HomeEntry] = []
        for k, p in enumerate(plans):
            plan = load_floorplan(p)
            key = plan.content_hash()
            out.append(
                {
                    "index": k,
                    "seed": seed * HOME_STRIDE + k,
                    "name": Path(p).stem,
                    "plan": str(p),
                    "plan_hash": key,
                    "split": split_of(key),
                    "shard": _shard_name(k),
                }
            )
        return out[:homes] if homes else out
    n = 10 if homes is None else homes
    if n < 1:
        raise DatasetError(f"--homes must be at least 1, got {n}")
    return [
        {
            "index": k,
            "seed": seed * HOME_STRIDE + k,
            "name": f"house-{seed * HOME_STRIDE + k}",
            "plan": None,
            "split": split_of(str(seed * HOME_STRIDE + k)),
            "shard": _shard_name(k),
        }
        for k in range(n)
    ]


def make_dataset(
    out: PathArg,
    homes: int | None = None,
    views: int = 50,
    seed: int = 0,
    plans: Sequence[PathArg] | None = None,
    workers: int = 1,
    size: tuple[int, int] = (320, 180),
    fov: float = 80.0,
    depth_maps: bool = False,
    conf: RenderConf | dict[str, object] | None = None,
    progress: bool = False,
    ray: bool | str | None = None,
    splits: Sequence[str] | None = None,
) -> dict[str, object]:
    """Render a dataset into folder ``out`` (see the module docstring); returns a summary.
    ``splits``: render only the homes of these splits (e.g. a test set alone; a home's split and
    shard are what the whole dataset would give it, so such a folder resumes into the whole).

    Homes are rendered by ``semtrack.parallel.map_tasks``: serially, on ``workers`` processes, or
    as Ray tasks (``ray``: True for a local cluster, or an address); a home's shard depends only
    on its seed, wherever it is rendered.

    :raises DatasetError: ``out`` holds a dataset made with other settings, or bad arguments.
    """
    from ..config import coerce, to_dict
    from ..floorplan import generator
    from .config import RENDERER_VERSION, CameraConf, RenderConf

    if views < 1:
        raise DatasetError(f"--views must be at least 1, got {views}")
    if workers < 1:
        raise DatasetError(f"--workers must be at least 1, got {workers}")
    if seed < 0:
        raise DatasetError(f"--seed must be non-negative, got {seed}")
    base = coerce(RenderConf, conf, "render")
    rconf = RenderConf(
        **{
            **{f: getattr(base, f) for f in base.__dataclass_fields__},
            "camera": CameraConf(int(size[0]), int(size[1]), float(fov)),
        }
    )
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    home_list = _homes(homes, plans, seed)
    if splits:
        unknown = sorted(set(splits) - set(SPLITS))
        if unknown:
            raise DatasetError(f"--splits: unknown split(s) {', '.join(unknown)}; expected {', '.join(SPLITS)}")
        home_list = [h for h in home_list if h["split"] in splits]
        if not home_list:
            raise DatasetError(f"none of the homes falls in split(s) {', '.join(splits)}; use more homes")
    settings: dict[str, object] = {
        "format": FORMAT,
        "version": VERSION,
        "renderer_version": RENDERER_VERSION,
        "generator": "semtrack.floorplan.generator.generate_house" if not plans else "plans",
        "generator_source_hash": _source_hash(generator.__file__),
        "seed": seed,
        "views_per_home": views,
        "depth_maps": depth_maps,
        "camera": rconf.camera.intrinsics,
        "render": to_dict(rconf),
        "split_rule": "sha256(home seed or plan hash) % 10: 0-7 train, 8 val, 9 test",
        "home_seed_rule": f"seed * {HOME_STRIDE} + index",
    }
    mpath = root / "manifest.json"
    if mpath.exists():
        old = json.loads(mpath.read_text())
        mine = {k: v for k, v in settings.items()}
        theirs = {k: old.get(k) for k in settings}
        if isinstance(theirs.get("render"), dict):
            # a dataset made before a RenderConf field existed was made with its default
            defaults = json.loads(json.dumps(to_dict(RenderConf())))
            theirs["render"] = {**{k: v for k, v in defaults.items() if k not in theirs["render"]}, **theirs["render"]}
        if json.loads(json.dumps(mine)) != theirs:
            diff = [k for k in settings if json.loads(json.dumps(mine[k])) != theirs[k]]
            raise DatasetError(
                f"{root} holds a dataset made with other settings ({', '.join(diff)}); use another folder"
            )
        known = {h["index"]: h for h in old.get("homes", [])}
        for h in home_list:
            if h["index"] in known and known[h["index"]]["seed"] != h["seed"]:
                raise DatasetError(f"{root}: home {h['index']} has another seed in the manifest")
    _write_manifest(mpath, {**settings, "homes": home_list, "complete": False})
    todo = [h for h in home_list if not _shard_ok(root / h["shard"])]
    t0 = time.perf_counter()
    jobs: list[_Job] = [(str(root), h, views, rconf, depth_maps) for h in todo]
    from ..parallel import map_tasks, report_failures

    results = map_tasks(
        _render_home,
        jobs,
        workers=workers,
        ray=ray,
        desc="shards",
        unit="home",
        progress=progress,
        describe=lambda j: f"home {j[1]['index']}, seed {j[1]['seed']}",
    )
    if report_failures(results, "home"):
        bad = [r for r in results if not r.ok]
        raise DatasetError(
            f"{len(bad)} of {len(jobs)} homes failed (the others are written; rerun to resume); "
            f"the first: {bad[0].input}: {bad[0].error}"
        )
    elapsed = time.perf_counter() - t0
    counts = {s: sum(views for h in home_list if h["split"] == s) for s in SPLITS}
    _write_manifest(mpath, {**settings, "homes": home_list, "complete": True, "views": counts})
    return {
        "dataset": str(root),
        "homes": len(home_list),
        "rendered_homes": len(todo),
        "kept_homes": len(home_list) - len(todo),
        "views": counts,
        "seconds": round(elapsed, 2),
        "workers": workers,
        "views_per_s": round(len(todo) * views / elapsed, 1) if todo and elapsed > 0 else None,
    }


def _init_worker() -> None:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def _source_hash(path: PathArg) -> str:
    return file_sha256(path)[:16]


def _write_manifest(path: Path, doc: Mapping[str, object]) -> None:
    from ..atomic import write_atomic

    write_atomic(path, (json.dumps(doc, indent=1) + "\n").encode())


def _shard_ok(path: Path) -> bool:
    if not path.exists():
        return False
    try:
        with np.load(path) as z:
            return "offsets" in z.files
    except Exception:  # a damaged shard is rendered again
        return False


def _render_home(job: _Job) -> str:
    root, home, views, conf, depth_maps = job
    from ..atomic import write_atomic
    from ..floorplan.generator import generate_house
    from ..floorplan.io import load_floorplan
    from .renderer import Renderer
    from .scene import build_scene
    from .views import STRATEGIES, ViewSampler

    plan = load_floorplan(home["plan"]) if home["plan"] else generate_house(home["seed"])
    scene = build_scene(plan, home["seed"], conf)
    sampler = ViewSampler(scene)
    renderer = Renderer(conf)
    rng = np.random.default_rng([home["seed"], 0x71E3])
    names = [s for s, _ in STRATEGIES]
    W, H = conf.camera.width, conf.camera.height
    blobs: list[np.ndarray] = []
    depth: list[np.ndarray] = []
    classes: list[np.ndarray] = []
    occl: list[np.ndarray] = []
    room: list[int] = []
    pose: list[tuple[float, float, float]] = []
    cam: list[tuple[float, float, float, float]] = []
    strat: list[int] = []
    dmaps: list[np.ndarray] = []
    cmaps: list[np.ndarray] = []
    for i in range(views):
        v, name = sampler.sample(rng)
        s = renderer.render(scene, v, seed=int(home["seed"]) * 7919 + i, depth_map=depth_maps, class_map=depth_maps)
        assert s.jpeg is not None  # rendered with jpeg=True
        blobs.append(np.frombuffer(s.jpeg, np.uint8))
        depth.append(s.depth)
        classes.append(s.classes)
        occl.append(s.occluded)
        room.append(ROOM_INDEX[s.room_type])
        pose.append((v.x, v.y, v.yaw))
        cam.append((v.height, v.pitch_deg, v.roll_deg, scene.ceiling))
        strat.append(names.index(name))
        if depth_maps:
            assert s.depth_map is not None and s.class_map is not None  # asked for
            dmaps.append(s.depth_map.astype(np.float16))
            cmaps.append(s.class_map)
    offsets = np.zeros(views + 1, np.int64)
    offsets[1:] = np.cumsum([len(b) for b in blobs])
    intr = conf.camera.intrinsics
    arrays = {
        "jpeg": np.concatenate(blobs),
        "offsets": offsets,
        "depth": np.stack(depth).astype(np.float32),
        "classes": np.stack(classes).astype(np.int8),
        "occluded": np.stack(occl).astype(np.int8),
        "room": np.asarray(room, np.int16),
        "pose": np.asarray(pose, np.float32),
        "camera": np.asarray(cam, np.float32),
        "strategy": np.asarray(strat, np.int8),
        "intrinsics": np.array([intr["fx"], intr["fy"], intr["cx"], intr["cy"], W, H], np.float64),
        "home": np.array([home["index"], home["seed"]], np.int64),
    }
    if depth_maps:
        arrays["depth_map"] = np.stack(dmaps)
        arrays["class_map"] = np.stack(cmaps)
    out = Path(root) / home["shard"]
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **arrays)  # plain arrays (np.load refuses pickles anyway)
    write_atomic(out, buf.getvalue())
    return str(out)


# ---------------------------------------------------------------------------- reading
def read_manifest(root: PathArg) -> Manifest:
    """A dataset's ``manifest.json`` (format and version checked)."""
    path = Path(root) / "manifest.json"
    if not path.exists():
        raise DatasetError(f"{root}: no manifest.json (not a dataset made by semtrack dataset make)")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise DatasetError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT:
        raise DatasetError(f"{path}: format {doc.get('format')!r}, expected {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise DatasetError(f"{path}: version {doc.get('version')!r}; this semtrack reads version {VERSION}")
    return cast(Manifest, doc)  # the fields of this format and version


def split_shards(root: PathArg, split: str = "train") -> list[Path]:
    """The existing shard files of a split ("train", "val", "test" or "all"), in home order."""
    if split not in SPLITS + ("all",):
        raise DatasetError(f"split must be one of {', '.join(SPLITS + ('all',))}, got {split!r}")
    doc = read_manifest(root)
    return [
        Path(root) / h["shard"]
        for h in doc["homes"]
        if (split == "all" or h["split"] == split) and (Path(root) / h["shard"]).exists()
    ]


def load_shard(path: PathArg) -> dict[str, np.ndarray]:
    """A shard's arrays (see the module docstring)."""
    try:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:
        raise DatasetError(f"{path}: cannot read shard ({exc})") from None


def decode_jpeg(shard: Mapping[str, np.ndarray], i: int) -> np.ndarray:
    """View ``i`` of a loaded shard as (H, W, 3) uint8 RGB.

    :raises DatasetError: the view's bytes are not a JPEG.
    """
    import cv2

    o = shard["offsets"]
    img = cv2.imdecode(shard["jpeg"][o[i] : o[i + 1]], cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError(f"view {i}: its bytes ({o[i]}..{o[i + 1]}) are not a JPEG image")
    return np.asarray(img)[..., ::-1]


def dataset_stats(root: PathArg, split: str = "train") -> dict[str, object]:
    """Class frequencies per ray, depth histogram, room types, fraction of rays hidden by
    furniture, view strategies and camera heights, over a split."""
    from .views import STRATEGIES

    shards = split_shards(root, split)
    if not shards:
        raise DatasetError(f"{root}: no shards in split {split!r}")
    keys = ("depth", "classes", "occluded", "room", "camera", "strategy")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for p in shards:
        s = load_shard(p)
        for k in keys:
            parts[k].append(s[k])
    depth, classes, occl, room, cam, strat = (np.concatenate(parts[k]) for k in keys)
    n = depth.shape[0]
    names = ("wall", "window", "door", "unknown")
    per_ray = {c: [round(float(v), 4) for v in (classes == k).mean(axis=0)] for k, c in enumerate(names)}
    edges = np.r_[np.arange(0, 4, 0.25), np.arange(4, 15.01, 1.0)]
    hist, _ = np.histogram(depth, bins=edges)
    rooms = {ROOM_TYPES[k]: int((room == k).sum()) for k in range(len(ROOM_TYPES)) if (room == k).any()}
    return {
        "split": split,
        "views": n,
        "homes": len(shards),
        "rays": int(depth.size),
        "class_frequency": {c: round(float((classes == k).mean()), 4) for k, c in enumerate(names)},
        "class_frequency_per_ray": per_ray,
        "depth_m": {
            "median": round(float(np.median(depth)), 3),
            "mean": round(float(depth.mean()), 3),
            "under_0.5": round(float((depth < 0.5).mean()), 4),
            "under_0.7": round(float((depth < 0.7).mean()), 4),
            "under_1": round(float((depth < 1.0).mean()), 4),
            "over_5": round(float((depth > 5.0).mean()), 4),
            "histogram_edges": [round(float(e), 2) for e in edges],
            "histogram_counts": [int(c) for c in hist],
        },
        "room_types": rooms,
        "furniture_occluded": {
            "any": round(float((occl > 0).mean()), 4),
            "at_eye_height": round(float((occl == 2).mean()), 4),
        },
        "strategies": {s: int((strat == k).sum()) for k, (s, _) in enumerate(STRATEGIES)},
        "camera_height_m": {
            "p5": round(float(np.percentile(cam[:, 0], 5)), 3),
            "median": round(float(np.median(cam[:, 0])), 3),
            "p95": round(float(np.percentile(cam[:, 0], 95)), 3),
        },
        "ceiling_m": {"min": round(float(cam[:, 3].min()), 3), "max": round(float(cam[:, 3].max()), 3)},
        "pitch_deg_std": round(float(cam[:, 1].std()), 3),
        "roll_deg_std": round(float(cam[:, 2].std()), 3),
    }
