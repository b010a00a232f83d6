"""The one shared place for test builders: small synthetic plans, data paths, recordings and the
helpers more than one test module uses (real data tests read ../shared/data). Fixtures built from
these live in conftest.py."""

from __future__ import annotations

import io
import json
from functools import cache
from pathlib import Path

import numpy as np

from semtrack.floorplan import Floorplan, Opening, Room, Wall, floorplan_from_dict, floorplan_to_dict
from semtrack.floorplan.generator import generate_house
from semtrack.geometry import Grid, compose, heading_bins, wrap_angle
from semtrack.io.mcap_writer import RecordingWriter
from semtrack.types import Observation, Odometry

SHARED = Path(__file__).resolve().parents[2] / "shared"
DATA = SHARED / "data" / "external"
R2V_DIR = DATA / "r2v_floorplans" / "floorplan_representation"
#: R2V folders we may develop and test on; 08, 09, 0a, 0c are held out.
R2V_DEV_FOLDERS = ("00", "01", "02", "03", "04", "05", "06", "07")


def box_floorplan(width: float = 4.0, height: float = 3.0, thickness: float = 0.1) -> Floorplan:
    """One rectangular room with an open door in the bottom wall and a window in the right wall."""
    w, h = width, height
    walls = [
        Wall((0, 0), (w, 0), thickness),
        Wall((w, 0), (w, h), thickness),
        Wall((w, h), (0, h), thickness),
        Wall((0, h), (0, 0), thickness),
    ]
    openings = [Opening("door", 0, (1.0, 0.0), (1.8, 0.0), True), Opening("window", 1, (w, 1.0), (w, 2.0))]
    rooms = [Room(((0, 0), (w, 0), (w, h), (0, h)), "bedroom")]
    return Floorplan(walls, openings, rooms, outline=((0, 0), (w, 0), (w, h), (0, h)), name="box")


def two_room_floorplan() -> Floorplan:
    """An asymmetric two-room plan: a 6 x 4 m living room and a 3 x 4 m kitchen to its right,
    joined by an open door; a closed entrance, and windows on outer walls."""
    walls = [
        Wall((0, 0), (9, 0), 0.2),
        Wall((9, 0), (9, 4), 0.2),
        Wall((9, 4), (0, 4), 0.2),
        Wall((0, 4), (0, 0), 0.2),
        Wall((6, 0), (6, 4), 0.1),
    ]
    openings = [
        Opening("door", 4, (6, 1.0), (6, 1.9), True),
        Opening("door", 0, (2.0, 0), (2.9, 0), False),
        Opening("window", 2, (4.5, 4), (2.5, 4)),
        Opening("window", 1, (9, 2.5), (9, 3.3)),
        Opening("window", 3, (0, 1.0), (0, 2.0)),
    ]
    rooms = [
        Room(((0, 0), (6, 0), (6, 4), (0, 4)), "living_room", "living"),
        Room(((6, 0), (9, 0), (9, 4), (6, 4)), "kitchen", "kitchen"),
    ]
    return Floorplan(walls, openings, rooms, outline=((0, 0), (9, 0), (9, 4), (0, 4)), name="two-room")


def r2v_dev_files(limit: int | None = None) -> list[Path]:
    """R2V annotation files from the development folders only, sorted."""
    files = sorted(p for f in R2V_DEV_FOLDERS for p in (R2V_DIR / f).rglob("*.txt"))
    return files[:limit] if limit else files


# --------------------------------------------------------------------------- recordings (tests/test_io_*)


def random_observation(rng: np.random.Generator, rays: int = 40) -> Observation:
    """Random depths, class and room-type probabilities."""
    s = rng.random((rays, 3)) + 0.05
    s /= s.sum(axis=1, keepdims=True)
    room = rng.random(13)
    return Observation(rng.random(rays) * 5 + 0.2, s, room / room.sum())


def chunk_records(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every MCAP Chunk record (opcode 0x06) before the footer, in file order:
    where a test damages a chunk."""
    chunks, pos = [], 8
    while pos < len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1 : pos + 9], "little")
        if op == 0x06:
            chunks.append((pos, length))
        if op == 0x02:
            break
        pos += 9 + length
    return chunks


def make_recording(
    num_frames=40, seed=0, plan=None, frames_per_chunk=4, compression="zstd", images=False, hook=None, output=None
):
    """A synthetic recording: a camera walking a gentle arc with random rays. Returns (bytes or
    path, list of (stamp, odometry, observation, ground truth))."""
    rng = np.random.default_rng(seed)
    plan = plan if plan is not None else two_room_floorplan()
    buf = output if output is not None else io.BytesIO()
    truth = []
    pose = np.array([1.0, 1.0, 0.3])
    with RecordingWriter(
        buf, plan, frames_per_chunk=frames_per_chunk, compression=compression, metadata={"frames": num_frames}
    ) as w:
        for k in range(num_frames):
            odo = None
            if k:
                delta = np.array([0.1, 0.01 * rng.standard_normal(), 0.05])
                pose = compose(pose, delta)
                odo = Odometry(delta + 0.001 * rng.standard_normal(3), np.diag([1e-4, 1e-4, 1e-4]))
            obs = random_observation(rng)
            stamp = 1_000_000_000 + k * 100_000_000
            kwargs = dict(odometry=odo, observation=obs, ground_truth=pose.copy())
            if images:
                kwargs["image"] = np.full((24, 32, 3), (k * 5) % 255, np.uint8)
            if hook is not None:
                kwargs = hook(k, kwargs)
            w.write_frame(stamp, **kwargs)
            truth.append((stamp, odo, obs, pose.copy()))
    return (buf.getvalue() if output is None else output), truth


# --------------------------------------------------------------------------- generated houses (generator, viz)


@cache
def generated_house(seed: int, symmetric: bool = False) -> Floorplan:
    """``generate_house(seed, symmetric=symmetric)``, built once per session (plans are immutable)."""
    return generate_house(seed, symmetric=symmetric)


# --------------------------------------------------------------------------- importers (test_floorplan_importers*)


def assert_round_trip(plan: Floorplan) -> None:
    """The plan survives the JSON dict format unchanged."""
    back = floorplan_from_dict(floorplan_to_dict(plan), max_extent_m=plan.max_extent_m)
    assert back == plan
    json.dumps(floorplan_to_dict(plan))  # plain JSON types only


def plan_extent(plan: Floorplan) -> tuple[float, float]:
    """Width and height of the plan between wall centre lines (bounds less half the thickest wall)."""
    xmin, ymin, xmax, ymax = plan.bounds
    pad = max(w.thickness for w in plan.walls) / 2
    return xmax - xmin - 2 * pad, ymax - ymin - 2 * pad


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` and return the path."""
    path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------- Structured3D annotations (importer, datasets)


def s3d_annotation(
    faces: list[tuple[str, list[tuple[float, float, float]]]], semantics: list[tuple[str, list[int]]]
) -> dict:
    """An annotation_3d.json from plane faces (type, corner loop in mm) and semantics
    (type, face indices), with junctions and lines shared between faces."""
    junctions, lines, line_of = [], [], {}
    plane_lines = []

    def junction(p):
        if p not in junctions:
            junctions.append(p)
        return junctions.index(p)

    for _, loop in faces:
        ids = [junction(p) for p in loop]
        row = set()
        for a, b in zip(ids, ids[1:] + ids[:1]):
            key = (min(a, b), max(a, b))
            if key not in line_of:
                line_of[key] = len(lines)
                lines.append(key)
            row.add(line_of[key])
        plane_lines.append(row)
    return {
        "junctions": [{"ID": k, "coordinate": list(p)} for k, p in enumerate(junctions)],
        "lines": [
            {
                "ID": k,
                "point": list(junctions[a]),
                "direction": [float(q - p) for p, q in zip(junctions[a], junctions[b])],
            }
            for k, (a, b) in enumerate(lines)
        ],
        "planes": [{"ID": k, "type": t, "normal": [0, 0, 1], "offset": 0} for k, (t, _) in enumerate(faces)],
        "semantics": [{"ID": k, "type": t, "planeID": ids} for k, (t, ids) in enumerate(semantics)],
        "planeLineMatrix": [[int(j in row) for j in range(len(lines))] for row in plane_lines],
        "lineJunctionMatrix": [[int(j in pair) for j in range(len(junctions))] for pair in lines],
    }


def s3d_two_rooms() -> dict:
    """A 4 x 3 m bedroom and a 2.9 x 3 m study behind a 100 mm wall, a 0.9 m door through that
    wall (its two faces), a 1 m window in the study's far wall."""

    def floor(x0, x1):
        return ("floor", [(x0, 0, 0), (x1, 0, 0), (x1, 3000, 0), (x0, 3000, 0)])

    def vertical(x, y0, y1, z0, z1):
        return ("wall", [(x, y0, z0), (x, y1, z0), (x, y1, z1), (x, y0, z1)])

    faces = [
        floor(0, 4000),
        floor(4100, 7000),
        vertical(4000, 1000, 1900, 0, 2000),
        vertical(4100, 1000, 1900, 0, 2000),
        vertical(7000, 1000, 2000, 900, 1900),
    ]
    return s3d_annotation(faces, [("bedroom", [0]), ("study", [1]), ("door", [2, 3]), ("window", [4]), ("outwall", [])])


# --------------------------------------------------------------------------- filters (test_track_*)


def make_grid(h: int = 80, w: int = 90, res: float = 0.1) -> Grid:
    """An ``h`` x ``w`` grid of ``res`` m cells with its corner at the origin."""
    return Grid((0.0, 0.0), res, (h, w))


def inner_support(grid: Grid, margin: int = 2) -> np.ndarray:
    """A support mask: every cell but a border ``margin`` cells wide."""
    s = np.zeros(grid.shape, bool)
    s[margin:-margin, margin:-margin] = True
    return s


def gauss_log_volume(grid: Grid, num_headings: int, pose, sxy=0.3, syaw=0.3, floor=-12.0) -> np.ndarray:
    """A synthetic (num_headings, H, W) log-likelihood volume peaked at ``pose``, floored at ``floor``."""
    c = grid.cell_centers()
    d2 = ((c[..., 0] - pose[0]) ** 2 + (c[..., 1] - pose[1]) ** 2) / sxy**2
    dyaw = wrap_angle(heading_bins(num_headings) - pose[2])
    ll = -0.5 * (d2[None] + (dyaw**2 / syaw**2)[:, None, None])
    return np.maximum(ll, floor).astype(np.float32)


def rmse_xy(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square position error between two (T, 3) trajectories, metres."""
    return float(np.sqrt(np.mean(np.sum((a[:, :2] - b[:, :2]) ** 2, axis=1))))


# --------------------------------------------------------------------------- localisation plans (test_localize*)
# Synthetic floorplans for the localisation tests and benchmarks (no generator needed).


def asymmetric_plan() -> Floorplan:
    """An 8 m x 6 m flat of three rooms with no symmetry: a living room (x < 5), a kitchen
    (x > 5, y < 3.5) and a bedroom (x > 5, y > 3.5); doors between them, an entrance door and
    windows of different widths on the outer walls."""
    W, H, X, Y = 8.0, 6.0, 5.0, 3.5
    walls = [
        Wall((0, 0), (W, 0)),  # 0 bottom
        Wall((W, 0), (W, H)),  # 1 right
        Wall((W, H), (0, H)),  # 2 top
        Wall((0, H), (0, 0)),  # 3 left
        Wall((X, 0), (X, H)),  # 4 living | east rooms
        Wall((X, Y), (W, Y)),  # 5 kitchen | bedroom
    ]
    openings = [
        Opening("window", 0, (1.0, 0), (2.6, 0)),
        Opening("window", 0, (6.2, 0), (7.2, 0)),
        Opening("window", 3, (0, 3.0), (0, 4.4)),
        Opening("window", 2, (6.0, H), (7.4, H)),
        Opening("window", 1, (W, 1.0), (W, 1.6)),
        Opening("door", 3, (0, 0.6), (0, 1.5), is_open=False),
        Opening("door", 4, (X, 2.0), (X, 2.9)),
        Opening("door", 4, (X, 4.6), (X, 5.4)),
        Opening("door", 5, (6.0, Y), (6.9, Y)),
    ]
    rooms = [
        Room(((0, 0), (X, 0), (X, H), (0, H)), "living_room", "living"),
        Room(((X, 0), (W, 0), (W, Y), (X, Y)), "kitchen", "kitchen"),
        Room(((X, Y), (W, Y), (W, H), (X, H)), "bedroom", "bedroom"),
    ]
    return Floorplan(walls, openings, rooms, outline=((0, 0), (W, 0), (W, H), (0, H)), name="asymmetric")


def tiny_plan() -> Floorplan:
    """A 3 m x 2 m room with one window and one closed door (brute-force volume tests)."""
    walls = [Wall((0, 0), (3, 0)), Wall((3, 0), (3, 2)), Wall((3, 2), (0, 2)), Wall((0, 2), (0, 0))]
    openings = [Opening("window", 0, (0.5, 0), (1.4, 0)), Opening("door", 1, (3, 0.4), (3, 1.2), is_open=False)]
    rooms = [Room(((0, 0), (3, 0), (3, 2), (0, 2)), "office")]
    return Floorplan(walls, openings, rooms, outline=((0, 0), (3, 0), (3, 2), (0, 2)), name="tiny")


_TYPES = ("living_room", "kitchen", "bedroom", "bathroom", "corridor", "office", "bedroom", "dining_room")


def grid_house(size_m: float = 20.0, rooms_per_side: int = 4, seed: int = 0) -> Floorplan:
    """A ``size_m`` x ``size_m`` home cut into ``rooms_per_side``^2 rooms, each interior wall with a
    door at a random place, windows at random places on the outer walls (benchmark plan)."""
    rng = np.random.default_rng(seed)
    n, s = rooms_per_side, size_m / rooms_per_side
    walls, openings = [], []
    outer = [
        ((0, 0), (size_m, 0)),
        ((size_m, 0), (size_m, size_m)),
        ((size_m, size_m), (0, size_m)),
        ((0, size_m), (0, 0)),
    ]
    for a, b in outer:
        walls.append(Wall(a, b))
        w = len(walls) - 1
        for r in range(n):
            if rng.random() < 0.7:
                t0 = r * s + rng.uniform(0.4, s - 2.0)
                width = rng.uniform(0.6, 1.6)
                pa, pb = np.asarray(a, float), np.asarray(b, float)
                u = (pb - pa) / size_m
                openings.append(Opening("window", w, tuple(pa + u * t0), tuple(pa + u * (t0 + width))))
    for k in range(1, n):
        for r in range(n):  # vertical wall pieces x = k*s, y in [r*s, (r+1)*s]
            walls.append(Wall((k * s, r * s), (k * s, (r + 1) * s)))
            y0 = r * s + rng.uniform(0.3, s - 1.2)
            if rng.random() < 0.8:
                openings.append(Opening("door", len(walls) - 1, (k * s, y0), (k * s, y0 + 0.9)))
            walls.append(Wall((r * s, k * s), ((r + 1) * s, k * s)))
            x0 = r * s + rng.uniform(0.3, s - 1.2)
            if rng.random() < 0.8:
                openings.append(
                    Opening("door", len(walls) - 1, (x0, k * s), (x0 + 0.9, k * s), is_open=bool(rng.random() < 0.85))
                )
    rooms = []
    for i in range(n):
        for j in range(n):
            x0, y0 = j * s, i * s
            rooms.append(
                Room(((x0, y0), (x0 + s, y0), (x0 + s, y0 + s), (x0, y0 + s)), _TYPES[int(rng.integers(len(_TYPES)))])
            )
    return Floorplan(
        walls,
        openings,
        rooms,
        outline=((0, 0), (size_m, 0), (size_m, size_m), (0, size_m)),
        name=f"grid{n}x{n}-{size_m:g}m",
    )


# ----------------------------------------------------------------- ray networks
def tiny_checkpoint(path, seed: int = 0):
    """A small, untrained ray network saved as a semtrack checkpoint (for wiring tests: its rays
    are meaningless, its interface real). Returns the path."""
    import torch

    from semtrack.nets.checkpoint import save_checkpoint
    from semtrack.nets.config import NetConf
    from semtrack.nets.model import RayNet

    conf = NetConf(input_width=64, input_height=36, small_width=0.5, feat_channels=32, depth_bins=32, sem_dim=16)
    torch.manual_seed(seed)
    save_checkpoint(path, RayNet(conf), conf)
    return path


# ----------------------------------------------------------------- ZInD files
def zind_local(points, rotation: float, scale: float, translation) -> list:
    """ZInD floor-frame points into a pano's local frame: the inverse of ZInD's documented
    ``Transformation2D.to_global`` (floor = local @ [[c, s], [-s, c]] * scale + translation)."""
    c, s = np.cos(np.radians(rotation)), np.sin(np.radians(rotation))
    rot = np.array([[c, s], [-s, c]])
    pts = (np.asarray(points, float).reshape(-1, 2) - np.asarray(translation, float)) / scale
    return (pts @ rot.T).tolist()


def zind_pano_column(local_xy, width: int = 1024) -> float:
    """The panorama column that shows a local floor point, by ZInD's documented
    ``TransformationSpherical``: azimuth theta = atan2(-x, y), column = (theta + pi) / 2pi * (W - 1)
    (theta = 0, local +y, is the centre column; a smaller column is left of it)."""
    x, y = float(local_xy[0]), float(local_xy[1])
    return (np.arctan2(-x, y) + np.pi) / (2 * np.pi) * (width - 1)


def zind_pano(
    label: str,
    pose,
    vertices,
    doors=(),
    windows=(),
    openings=(),
    internal=(),
    raw=None,
    is_primary: bool = True,
    image_path: str = "",
) -> dict:
    """A ZInD pano record with only documented fields. Geometry is given in the floor frame (ZInD
    coordinates, as ZInD stores them: no flip) and stored in the pano's local frame; ``pose`` is
    (tx, ty, rotation_deg, scale); doors/windows/openings are (a, b) end pairs stored as ZInD's
    triplets (left end, right end, (bottom, top) heights); ``raw`` the partial room's own outline
    (``layout_raw``, default the complete one)."""
    tx, ty, rotation, scale = pose
    t = {"rotation": rotation, "scale": scale, "translation": [tx, ty]}

    def loc(pts):
        return zind_local(pts, rotation, scale, (tx, ty))

    def triplets(items, heights):
        out = []
        for a, b in items:
            out += loc([a, b]) + [list(heights)]
        return out

    layout = {
        "vertices": loc(vertices),
        "doors": triplets(doors, (-1.0, 1.1)),
        "windows": triplets(windows, (0.0, 0.8)),
        "openings": triplets(openings, (-1.0, 1.3)),
        "internal": [loc(p) for p in internal],
    }
    return {
        "label": label,
        "is_primary": is_primary,
        "is_inside": True,
        "camera_height": 1.0,
        "ceiling_height": 2.5,
        "floor_number": 1,
        "image_path": image_path,
        "floor_plan_transformation": t,
        "layout_raw": {"vertices": loc(vertices if raw is None else raw), "doors": [], "windows": [], "openings": []},
        "layout_complete": layout,
    }


def _box(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


#: Metres per ZInD coordinate of the two floors of ``zind_two_floor_home``.
ZIND_SCALES = {"floor_01": 2.0, "floor_02": 0.5}


def zind_two_floor_home() -> dict:
    """A two-floor ZInD ``zind_data.json`` (as a dict) built from the documented fields only.

    Floor-frame metres below (ZInD's frame, before the importer's y flip), stored divided by
    ``ZIND_SCALES``. Floor 1 (``merger`` and ``redraw``): an open-plan room (0,0)-(6,4) of four
    partial rooms labelled Kitchen 2 x 2 m, Living Room 4 x 4 m, Kitchen 2 x 2 m and Entry
    0.6 x 0.6 m (the first label and the most frequent is Kitchen; by area the living room
    wins); a bedroom (6.1,0)-(9,4) behind a 0.1 m wall gap; a bathroom (0,4.12)-(3,6) and a
    hallway (3.15,4.15)-(9,6) behind 0.12-0.15 m gaps. Every door between two rooms is listed
    by both rooms (a little apart, as annotators draw them); the open-plan room and the hallway
    share an ``openings`` passage x 4-5.5; a kitchen island is an ``internal`` polygon.
    ``redraw`` adds a closet (9.1,0)-(10.5,1.5) no panorama saw, pinned "Closet". Floor 2
    (``merger`` only): two bedrooms (0,0)-(4,3.5) and (4.1,0)-(8,3.5), a door listed by both,
    and a stair hall (0,3.6)-(8,5) with doors to both.
    """
    s1 = ZIND_SCALES["floor_01"]

    def u1(pts):  # metres -> floor_01 coordinates
        return (np.asarray(pts, float) / s1).tolist()

    def pair1(items):
        return [(u1(a), u1(b)) for a, b in items]

    open_plan = _box(0, 0, 6, 4)
    bedroom = _box(6.1, 0, 9, 4)
    bath = _box(0, 4.12, 3, 6)
    hall = _box(3.15, 4.15, 9, 6)
    island = _box(4.5, 1.0, 5.5, 1.6)
    door_ab = ([6.0, 1.0], [6.0, 1.9]), ([6.1, 1.02], [6.1, 1.92])
    door_ac = ([1.0, 4.0], [1.8, 4.0]), ([1.02, 4.12], [1.82, 4.12])
    door_bd = ([7.0, 4.0], [7.9, 4.0]), ([7.0, 4.15], [7.9, 4.15])
    passage = ([4.0, 4.0], [5.5, 4.0]), ([4.0, 4.15], [5.5, 4.15])
    window_a = ([1.0, 0.0], [3.0, 0.0])
    window_b = ([9.0, 1.5], [9.0, 2.5])
    common = dict(vertices=u1(open_plan), internal=[u1(island)])
    open_plan_doors = pair1([door_ab[0], door_ac[0]])
    parts = [  # (label, raw outline, pano position): partial rooms of the open-plan room
        ("Kitchen", _box(4, 0, 6, 2), (5.0, 0.5)),
        ("Living Room", _box(0, 0, 4, 4), (2.0, 2.0)),
        ("Kitchen", _box(4, 2, 6, 4), (5.0, 3.0)),
        ("Entry", _box(0, 0, 0.6, 0.6), (0.3, 0.3)),
    ]
    complete_01 = {}
    for k, (label, raw, (px, py)) in enumerate(parts, start=1):
        pano = zind_pano(
            label,
            (px / s1, py / s1, 25.0 * k, 1.0 + 0.1 * k),
            doors=open_plan_doors,
            windows=pair1([window_a]),
            openings=pair1([passage[0]]),
            raw=u1(raw),
            is_primary=k == 2,
            image_path=f"panos/floor_01_partial_room_0{k}_pano_{k}.jpg",
            **common,
        )
        complete_01[f"partial_room_0{k}"] = {f"pano_{k}": pano}
    floor_01 = {
        "complete_room_01": complete_01,
        "complete_room_02": {
            "partial_room_05": {
                "pano_5": zind_pano(
                    "Primary Bedroom",
                    (7.5 / s1, 2.0 / s1, -70.0, 0.9),
                    u1(bedroom),
                    doors=pair1([door_ab[1], door_bd[0]]),
                    windows=pair1([window_b]),
                    image_path="panos/floor_01_partial_room_05_pano_5.jpg",
                )
            }
        },
        "complete_room_03": {
            "partial_room_06": {
                "pano_6": zind_pano(
                    "Bathroom",
                    (1.5 / s1, 5.0 / s1, 180.0, 1.2),
                    u1(bath),
                    doors=pair1([door_ac[1]]),
                    image_path="panos/floor_01_partial_room_06_pano_6.jpg",
                )
            }
        },
        "complete_room_04": {
            "partial_room_07": {
                "pano_7": zind_pano(
                    "Hallway",
                    (6.0 / s1, 5.0 / s1, 110.0, 1.0),
                    u1(hall),
                    doors=pair1([door_bd[1]]),
                    openings=pair1([passage[1]]),
                    image_path="panos/floor_01_partial_room_07_pano_7.jpg",
                )
            }
        },
    }
    closet = _box(9.1, 0, 10.5, 1.5)
    door_be = ([9.0, 0.3], [9.0, 1.1]), ([9.1, 0.3], [9.1, 1.1])
    redraw_01 = {  # the final plan: ZInD floor coordinates directly, doors as point pairs
        "room_01": {"vertices": u1(open_plan), "doors": [u1(door_ab[0]), u1(door_ac[0])], "windows": [u1(window_a)]},
        "room_02": {
            "vertices": u1(bedroom),
            "doors": [u1(door_ab[1]), u1(door_bd[0]), u1(door_be[0])],
            "windows": [u1(window_b)],
            "pins": [{"position": u1([7.5, 2.0]), "label": "Bedroom"}],
        },
        "room_03": {"vertices": u1(bath), "doors": [u1(door_ac[1])], "windows": [], "pins": []},
        "room_04": {"vertices": u1(hall), "doors": [u1(door_bd[1])], "windows": []},
        "room_05": {
            "vertices": u1(closet),
            "doors": [u1(door_be[1])],
            "windows": [],
            "pins": [{"position": u1([9.8, 0.7]), "label": "Closet"}],
        },
    }
    for room in redraw_01.values():
        room.setdefault("pins", [])

    s2 = ZIND_SCALES["floor_02"]

    def u2(pts):
        return (np.asarray(pts, float) / s2).tolist()

    def pair2(items):
        return [(u2(a), u2(b)) for a, b in items]

    bed_1, bed_2, stairs = _box(0, 0, 4, 3.5), _box(4.1, 0, 8, 3.5), _box(0, 3.6, 8, 5)
    door_12 = ([4.0, 1.0], [4.0, 1.8]), ([4.1, 1.0], [4.1, 1.8])
    door_1s = ([1.0, 3.5], [1.9, 3.5]), ([1.0, 3.6], [1.9, 3.6])
    door_2s = ([6.0, 3.5], [6.9, 3.5]), ([6.0, 3.6], [6.9, 3.6])
    floor_02 = {
        "complete_room_01": {
            "partial_room_01": {
                "pano_8": zind_pano(
                    "Bedroom",
                    (1.0 / s2, 1.5 / s2, 15.0, 1.0),
                    u2(bed_1),
                    doors=pair2([door_12[0], door_1s[0]]),
                    windows=pair2([([0.0, 1.0], [0.0, 2.2])]),
                    image_path="panos/floor_02_partial_room_01_pano_8.jpg",
                )
            }
        },
        "complete_room_02": {
            "partial_room_02": {
                "pano_9": zind_pano(
                    "Bedroom 2",
                    (6.0 / s2, 1.0 / s2, -135.0, 1.3),
                    u2(bed_2),
                    doors=pair2([door_12[1], door_2s[0]]),
                    image_path="panos/floor_02_partial_room_02_pano_9.jpg",
                )
            }
        },
        "complete_room_03": {
            "partial_room_03": {
                "pano_10": zind_pano(
                    "Stairs",
                    (4.0 / s2, 4.3 / s2, 60.0, 0.8),
                    u2(stairs),
                    doors=pair2([door_1s[1], door_2s[1]]),
                    image_path="panos/floor_02_partial_room_03_pano_10.jpg",
                )
            }
        },
    }
    return {
        "scale_meters_per_coordinate": dict(ZIND_SCALES),
        "merger": {"floor_01": floor_01, "floor_02": floor_02},
        "redraw": {"floor_01": redraw_01},
        "floorplan_to_redraw_transformation": {
            "floor_01": {
                "translation": [0.0, 0.0],
                "rotation": 0.0,
                "scale": 1.0,
                "image_path": "floor_plans/floor_01.png",
            }
        },
    }


def run_cli(argv, capsys) -> tuple[int, str, str]:
    """``semtrack ARGV`` in this process: (exit code, stdout, stderr); argparse's exit counts."""
    from semtrack.cli import main

    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err
