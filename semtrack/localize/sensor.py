"""Ray predictors: the interface the learned networks implement, and a simulated sensor.

``SimulatedSensor`` casts the 40 rays of a ground-truth pose exactly (``RayCaster``, at
``yaw + ray_angles()``) and corrupts them the way the paper's networks fail (its "Limitations"
figure: windows read as doors, window extents misjudged, small windows missed; furniture in
front of walls; a room classifier right 72.1 % of the time on S3D).

The ``noisy`` preset, per ray unless said otherwise (see ``SensorConf`` for every field):

- depth: multiplicative log-normal error, ``d * exp(s + e_r)``, a per-image scale error
  ``s ~ N(0, 0.05^2)`` (monocular depth is ambiguous in scale) and a per-ray error ``e_r`` of
  standard deviation 0.10 (10 % relative error), correlated over ~1.5 neighbouring rays (network
  errors are smooth across image columns). Outliers: occluder segments of 1-4 adjacent rays
  covering 5 % of the rays on average, each read at 30-90 % of the true depth (furniture in
  front of the wall). The paper reports no per-ray depth error of its networks; these are the
  numbers the project brief asks for. On generated homes they give a depth-only volume at
  R@1 m 30 deg ~34 % (the paper's F3Loc on S3D: 21.3 %) and the full method ~67 % (paper:
  57.5 %): generated homes are smaller and tidier than S3D's, so read the noisy tables as an
  optimistic regime; ``SensorConf(depth_rel_std=0.2)`` is harsher.
- semantics: a true UNKNOWN (no hit) is read as WALL (the networks predict 3 classes). Segment
  errors first: a whole window read as a door with probability 0.15 and a door as a window
  with 0.10 (the paper's row-1 failure), a small window (<= 2 rays) missed entirely (read as
  wall) with 0.5, each class boundary shifted by one ray with 0.3 (window extent misjudged,
  row 3). Then per-ray confusions: wall -> window/door 2 % each, window -> wall 6 % / door 4 %,
  door -> wall 6 % / window 4 %. The probabilities are a softened one-hot of the corrupted label
  (its probability uniform in [0.55, 0.95], the rest split evenly).
- room type: the room polygon containing the camera gives the true type; the prediction is right
  with probability 0.72 (S3D: 72.1 %). Confidence of a right prediction ~ U(0.6, 1.0), of a wrong
  one ~ U(0.35, 0.9): the paper's Fig. "room confidence" shows right answers mostly above 0.8 and
  wrong ones spread out, so 50 % of right and 18 % of wrong predictions pass T_room = 0.8
  (12 % of the applied masks are the wrong room type).
  A wrong label is another type present in the plan with probability 0.7 (the confusing kind),
  any other type otherwise.

With ``SensorConf(emit_depth_b=True)`` the sensor also reports the spread it knows each depth ray
has (``Observation.depth_b``, the Laplace scale of the log depth, as a network's spread head
would): ``sqrt(depth_scale_std^2 + depth_rel_std^2) / sqrt(2)`` (the Laplace of that standard
deviation) for a ray it only perturbed, and E|log f| over the occluder factor range (0.56 for
0.3-0.9) for a ray it put in an occluder segment. It draws the same random numbers either way:
the observations differ only in ``depth_b``, so on and off compare on the same rays.

The ``oracle`` preset returns exact depth, exact labels (UNKNOWN as WALL) with probability 1 and
the true room type with probability 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from ..config import (
    ANGLE_DEG,
    NON_NEGATIVE,
    NON_NEGATIVE_INT,
    POSITIVE,
    POSITIVE_INT,
    PROBABILITY,
    Range,
    check_ranges,
    coerce,
)
from ..errors import ConfigError, ObservationError
from ..floorplan.model import Floorplan
from ..maps import PlanMaps
from ..rays.cast import DEFAULT_MAX_RANGE
from ..semantics import NUM_SEMANTIC_CLASSES, ROOM_INDEX, ROOM_TYPES, RayClass
from ..types import DEFAULT_FOV_DEG, DEFAULT_NUM_RAYS, Observation, ray_angles

if TYPE_CHECKING:
    from shapely.prepared import PreparedGeometry


@dataclass(frozen=True)
class SensorFrame:
    """What a ray predictor receives for one image.

    :param image: (h, w, 3) uint8 RGB, or None (the simulated sensor needs none).
    :param pose: (3,) ground-truth (x, y, yaw) metres / radians, for simulation; or None.
    """

    image: np.ndarray | None = None
    pose: np.ndarray | None = None


@runtime_checkable
class RayPredictor(Protocol):
    """Anything that turns a frame into predicted rays: the learned networks or ``SimulatedSensor``."""

    def predict(self, frame: SensorFrame) -> Observation: ...


@dataclass(frozen=True)
class SensorConf:
    """Corruption of the simulated sensor (defaults = the ``noisy`` preset; see module doc)."""

    num_rays: int = DEFAULT_NUM_RAYS
    fov_deg: float = DEFAULT_FOV_DEG
    max_range: float = DEFAULT_MAX_RANGE
    #: per-image log-scale error (std), and per-ray log depth error (std) and its correlation
    #: length in rays (Gaussian smoothing sigma; 0 = independent rays)
    depth_scale_std: float = 0.05
    depth_rel_std: float = 0.10
    depth_corr_rays: float = 1.5
    #: expected fraction of rays in occluder segments, segment length range, depth factor range
    outlier_fraction: float = 0.05
    outlier_max_len: int = 4
    outlier_factor_min: float = 0.3
    outlier_factor_max: float = 0.9
    #: segment-level semantic errors
    window_as_door: float = 0.15
    #: Also the per-ray door -> window confusion below. This field used to be declared twice, 0.10
    #: here (the segment error the module doc describes) and 0.04 with the per-ray confusions; the
    #: later declaration won, so 0.04 is what every run and table has used for both. Kept at
    #: 0.04 so that results do not change; separate segment and per-ray fields would change them.
    door_as_window: float = 0.04
    small_window_rays: int = 2
    small_window_missed: float = 0.5
    boundary_shift: float = 0.3
    #: per-ray confusions (probabilities of reading the other classes)
    wall_as_window: float = 0.02
    wall_as_door: float = 0.02
    window_as_wall: float = 0.06
    window_as_door_ray: float = 0.04
    door_as_wall: float = 0.06
    # door_as_window (0.04, above) is the per-ray door -> window probability too
    #: probability given to the predicted label, uniform in [min, max]
    label_conf_min: float = 0.55
    label_conf_max: float = 0.95
    #: room head: accuracy, confidence ranges of right and wrong predictions
    room_accuracy: float = 0.72
    room_conf_right_min: float = 0.6
    room_conf_right_max: float = 1.0
    room_conf_wrong_min: float = 0.35
    room_conf_wrong_max: float = 0.9
    room_wrong_in_plan: float = 0.7
    #: exact rays and labels, confident true room (the oracle preset)
    exact: bool = False
    #: report each depth ray's spread (``Observation.depth_b``; see the module doc); off: None
    emit_depth_b: bool = False

    #: Each setting's range (``config.check_ranges``).
    RANGES: ClassVar[dict[str, Range]] = {
        "num_rays": Range(1, 3600, "a positive integer (at most 3600)", integer=True),
        "fov_deg": ANGLE_DEG,
        "max_range": Range(0.0, 1000.0, "a range in (0, 1000] metres", low_open=True),
        **dict.fromkeys(("depth_scale_std", "depth_rel_std", "depth_corr_rays"), NON_NEGATIVE),
        "outlier_max_len": POSITIVE_INT,
        "small_window_rays": NON_NEGATIVE_INT,
        **dict.fromkeys(("outlier_factor_min", "outlier_factor_max"), POSITIVE),
        **dict.fromkeys(
            (
                "outlier_fraction", "window_as_door", "door_as_window", "small_window_missed", "boundary_shift",
                "wall_as_window", "wall_as_door", "window_as_wall", "window_as_door_ray", "door_as_wall",
                "label_conf_min", "label_conf_max", "room_accuracy", "room_conf_right_min", "room_conf_right_max",
                "room_conf_wrong_min", "room_conf_wrong_max", "room_wrong_in_plan",
            ),
            PROBABILITY,
        ),
    }  # fmt: skip

    def __post_init__(self) -> None:
        pairs = [
            (f"{k}_min", f"{k}_max") for k in ("outlier_factor", "label_conf", "room_conf_right", "room_conf_wrong")
        ]
        check_ranges(self, pairs=pairs)


PRESETS = {
    "noisy": SensorConf(),
    "oracle": SensorConf(exact=True),
}


def sensor_conf(preset: str | SensorConf | dict[str, object] | None) -> SensorConf:
    """A preset name (``noisy``, ``oracle``), a SensorConf, a dict of overrides of ``noisy``, or
    None (``noisy``)."""
    if preset is None or isinstance(preset, (SensorConf, dict)):
        return coerce(SensorConf, preset, "sensor")
    if preset not in PRESETS:
        raise ConfigError(f"unknown sensor preset {preset!r}; known: {', '.join(PRESETS)}")
    return PRESETS[preset]


#: The spread reported for an exact ray (the oracle preset with ``emit_depth_b``).
_EXACT_B = 1e-3


class SimulatedSensor:
    """Simulated depth + semantic rays + room head for a plan.

    :param plan: the plan's ``PlanMaps`` (its ``caster(conf.max_range)`` casts the rays: pass
        the localizer's maps to share its caster), or a ``Floorplan`` to build maps for
        (``PlanMaps.of``; the sensor needs no grid).
    :param preset: ``"noisy"``, ``"oracle"`` or a ``SensorConf``.
    :param seed: seed of the sensor's numpy Generator (same seed, same poses -> same outputs).
    """

    def __init__(
        self, plan: Floorplan | PlanMaps, preset: str | SensorConf = "noisy", seed: int | np.random.SeedSequence = 0
    ) -> None:
        self.maps = PlanMaps.of(plan)
        self.plan = self.maps.plan
        self.conf = sensor_conf(preset)
        self.rng = np.random.default_rng(seed)
        self.caster = self.maps.caster(self.conf.max_range)
        self.angles = ray_angles(self.conf.num_rays, self.conf.fov_deg)
        self._room_polys: list[tuple[PreparedGeometry, int]] | None = None
        self._plan_types = sorted({ROOM_INDEX[r.type] for r in self.plan.rooms})

    # ------------------------------------------------------------------ interface
    def predict(self, frame: SensorFrame) -> Observation:
        if frame.pose is None:
            raise ObservationError("SimulatedSensor.predict: the frame has no ground-truth pose")
        return self.observe(frame.pose)

    def observe(self, pose_xyyaw: ArrayLike) -> Observation:
        """Predicted rays for a camera at pose (x, y, yaw) (metres, radians)."""
        pose = np.asarray(pose_xyyaw, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ObservationError(f"SimulatedSensor.observe: pose must be 3 finite numbers, got {pose!r}")
        hits = self.caster.cast(pose[None, :2], (pose[2] + self.angles)[None])
        depth, cls = hits.depth[0], hits.cls[0].astype(np.int64)
        labels = np.where(cls == int(RayClass.UNKNOWN), int(RayClass.WALL), cls)
        room_true = self.room_type_at(pose[:2])
        c = self.conf
        if c.exact:
            probs = np.eye(NUM_SEMANTIC_CLASSES)[labels]
            room = np.zeros(len(ROOM_TYPES))
            room[room_true] = 1.0
            exact_b = np.full(depth.shape, _EXACT_B) if c.emit_depth_b else None
            return Observation(depth, probs, room, c.fov_deg, exact_b)
        depth, occluded = self._corrupt_depth(depth)
        labels = self._corrupt_labels(labels)
        depth_b = self.depth_spread(occluded) if c.emit_depth_b else None
        return Observation(depth, self._soft_probs(labels), self._room_probs(room_true), c.fov_deg, depth_b)

    def depth_spread(self, occluded: np.ndarray) -> np.ndarray:
        """The honest spread (Laplace scale of the log depth) of each ray, (R,): the nominal one
        of the log-normal error, or that of an occluder's factor where ``occluded`` (R,) bool."""
        c = self.conf
        nominal = max(float(np.hypot(c.depth_scale_std, c.depth_rel_std)) / np.sqrt(2.0), _EXACT_B)
        lo, hi = c.outlier_factor_min, c.outlier_factor_max
        if hi > lo:  # E|log f|, f ~ U(lo, hi), f <= 1
            occ = -((hi * np.log(hi) - hi) - (lo * np.log(lo) - lo)) / (hi - lo)
        else:
            occ = -np.log(hi)
        return np.where(occluded, max(float(occ), nominal), nominal)

    def room_type_at(self, xy: ArrayLike) -> int:
        """Index in ROOM_TYPES of the room polygon containing xy (``other`` if none)."""
        if self._room_polys is None:
            from shapely.geometry import Polygon
            from shapely.prepared import prep

            self._room_polys = [(prep(Polygon(r.polygon)), ROOM_INDEX[r.type]) for r in self.plan.rooms]
        from shapely.geometry import Point

        xy = np.asarray(xy)
        p = Point(float(xy[0]), float(xy[1]))
        for poly, t in self._room_polys:
            if poly.contains(p):
                return t
        return ROOM_INDEX["other"]

    # ------------------------------------------------------------------ corruption
    def _corrupt_depth(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The corrupted depths, and which rays an occluder segment replaced (R,) bool."""
        c, rng, n = self.conf, self.rng, int(depth.shape[0])
        occluded = np.zeros(n, bool)
        e = rng.standard_normal(n)
        if c.depth_corr_rays > 0:
            r = int(np.ceil(3 * c.depth_corr_rays))
            k = np.exp(-0.5 * (np.arange(-r, r + 1) / c.depth_corr_rays) ** 2)
            k /= np.sqrt((k**2).sum())  # keeps unit variance
            e = np.convolve(np.pad(e, r, mode="reflect"), k, mode="valid")
        out = depth * np.exp(c.depth_scale_std * rng.standard_normal() + c.depth_rel_std * e)
        if c.outlier_fraction > 0:
            mean_len = (1 + c.outlier_max_len) / 2
            for _ in range(rng.poisson(c.outlier_fraction * n / mean_len)):
                length = int(rng.integers(1, c.outlier_max_len + 1))
                start = int(rng.integers(0, n))
                out[start : start + length] = depth[start : start + length] * rng.uniform(
                    c.outlier_factor_min, c.outlier_factor_max
                )
                occluded[start : start + length] = True
        return np.clip(out, 0.05, c.max_range), occluded

    def _corrupt_labels(self, labels: np.ndarray) -> np.ndarray:
        c, rng = self.conf, self.rng
        out = labels.copy()
        W, WIN, D = int(RayClass.WALL), int(RayClass.WINDOW), int(RayClass.DOOR)
        # segment errors on runs of the true labels
        for start, end, lab in _runs(labels):
            if lab == WIN:
                if end - start <= c.small_window_rays and rng.random() < c.small_window_missed:
                    out[start:end] = W
                elif rng.random() < c.window_as_door:
                    out[start:end] = D
            elif lab == D and rng.random() < c.door_as_window:
                out[start:end] = WIN
        # boundaries shifted by one ray (an extent misjudged)
        for b in np.flatnonzero(out[1:] != out[:-1]) + 1:
            if rng.random() < c.boundary_shift:
                if rng.random() < 0.5:
                    out[b] = out[b - 1]
                else:
                    out[b - 1] = out[b]
        # independent per-ray confusions
        conf = np.array(
            [
                [1 - c.wall_as_window - c.wall_as_door, c.wall_as_window, c.wall_as_door],
                [c.window_as_wall, 1 - c.window_as_wall - c.window_as_door_ray, c.window_as_door_ray],
                [c.door_as_wall, c.door_as_window, 1 - c.door_as_wall - c.door_as_window],
            ]
        )
        u = rng.random(int(out.shape[0]))
        cum = np.cumsum(conf[out], axis=1)
        return np.minimum((u[:, None] > cum).sum(axis=1), NUM_SEMANTIC_CLASSES - 1)

    def _soft_probs(self, labels: np.ndarray) -> np.ndarray:
        c, n = self.conf, int(labels.shape[0])
        top = self.rng.uniform(c.label_conf_min, c.label_conf_max, n)
        probs = np.repeat(((1 - top) / (NUM_SEMANTIC_CLASSES - 1))[:, None], NUM_SEMANTIC_CLASSES, axis=1)
        probs[np.arange(n), labels] = top
        return probs

    def _room_probs(self, true_type: int) -> np.ndarray:
        c, rng, T = self.conf, self.rng, len(ROOM_TYPES)
        if rng.random() < c.room_accuracy:
            label, conf = true_type, rng.uniform(c.room_conf_right_min, c.room_conf_right_max)
        else:
            in_plan = [t for t in self._plan_types if t != true_type]
            others = [t for t in range(T) if t != true_type]
            pool = in_plan if in_plan and rng.random() < c.room_wrong_in_plan else others
            label = int(pool[rng.integers(len(pool))])
            conf = rng.uniform(c.room_conf_wrong_min, c.room_conf_wrong_max)
        rest = rng.dirichlet(np.full(T - 1, 2.0)) * (1 - conf)
        if rest.max() >= conf:  # the remainder never outweighs the predicted label
            rest = np.full(T - 1, (1 - conf) / (T - 1))
        probs = np.empty(T)
        probs[label] = conf
        probs[np.arange(T) != label] = rest
        return probs / probs.sum()


def _runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """(start, end exclusive, label) of each run of equal labels."""
    edges = np.flatnonzero(np.diff(labels)) + 1
    starts = np.r_[0, edges]
    ends = np.r_[edges, labels.shape[0]]
    return [(int(s), int(e), int(labels[s])) for s, e in zip(starts, ends)]


__all__ = ["RayPredictor", "SensorFrame", "SensorConf", "SimulatedSensor", "PRESETS", "sensor_conf"]
