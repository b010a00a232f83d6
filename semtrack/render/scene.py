"""A renderable home: a floorplan extruded to a ceiling height, with its materials, furniture and
lights drawn once per home from a seed (``build_scene``).

Everything the compiled kernels need is packed here into flat numpy arrays: the caster's
obstacle edges with their normals and the opening each belongs to, open doorways (for lintels),
a room-index raster (which room a floor point or a wall face belongs to), per-room materials
and lights, textures, furniture boxes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from shapely.geometry import Polygon

from ..floorplan.model import Floorplan
from ..floorplan.segments import Segments
from ..rays.cast import RayCaster
from ..semantics import RayClass
from . import materials as mat
from .config import RenderConf, RenderError
from .furniture import CLUTTER_MATERIALS, FLAT_DECOR, MATERIALS, M, place_clutter, place_furniture

ROOM_RASTER_RES = 0.05  # metres per cell of the room-index raster
#: Opening kinds in ``Scene.op_kind``.
OP_WINDOW, OP_CLOSED_DOOR = 0, 1


@dataclass
class Scene:
    """One home, ready to render. Build with ``build_scene``; arrays are read-only inputs of the
    kernels (``kernels.py``)."""

    plan: Floorplan
    seed: int
    conf: RenderConf
    caster: RayCaster
    ceiling: float
    door_height: float
    sill: float
    window_top: float
    # Set by build_scene:
    # obstacle edges (the caster's) with their unit normals, class, opening index (-1 wall), jamb flag
    edges: np.ndarray = field(init=False, repr=False)
    edge_cls: np.ndarray = field(init=False, repr=False)
    edge_info: np.ndarray = field(init=False, repr=False)  # (E, 4): nx, ny, opening, jamb
    openings: np.ndarray = field(init=False, repr=False)  # (O, 12) see _opening_table
    doorways: np.ndarray = field(init=False, repr=False)  # (D, 8): ax, ay, ux, uy, nx, ny, width, half
    room_map: np.ndarray = field(init=False, repr=False)  # int16 (H, W), -1 outside rooms
    room_map_origin: tuple[float, float] = (0.0, 0.0)
    room_types: tuple[str, ...] = ()
    room_params: np.ndarray = field(init=False, repr=False)  # (R + 1, 16), last row = outside
    lights: np.ndarray = field(init=False, repr=False)  # (L, 11): x, y, z, r, g, b, dx, dy, dz, room, fixture
    light_start: np.ndarray = field(init=False, repr=False)  # (R + 2,) CSR by room (row R: outside)
    home_params: np.ndarray = field(init=False, repr=False)  # (24,) see build_scene
    textures: np.ndarray = field(init=False, repr=False)  # (T, S, S, 3) float32
    tex_scale: np.ndarray = field(init=False, repr=False)  # (T,) texels per metre
    boxes: np.ndarray = field(init=False, repr=False)  # (B, 10) furniture.BOX_FIELDS
    box_look: np.ndarray = field(init=False, repr=False)  # (B, 4): texture, r, g, b tint
    footprints: list[Polygon] = field(repr=False, default_factory=list)
    op_room: np.ndarray = field(init=False, repr=False)  # (O,) room on a window's inner side
    # Photo styles only (RenderConf.material_set, clutter_set, ao_strength, bounce_strength):
    #: (B,) bool: flat wall decor (pictures, mirrors, radiators), not counted as occluding.
    decor: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, bool))
    #: float32 raster (room_map's grid) of how enclosed each floor point is (walls and
    #: furniture nearby, blurred): the soft ambient occlusion of the photo styles.
    ao_map: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((1, 1), np.float32))
    #: (R + 1, 3) colour of each room's floor relative to its mean (the bounce light's tint).
    bounce: np.ndarray = field(repr=False, default_factory=lambda: np.ones((1, 3)))
    #: per room: the texture families of its walls and floor ("default" when unchanged).
    surface_families: tuple[tuple[str, str], ...] = ()

    @property
    def num_rooms(self) -> int:
        return len(self.room_types)

    def room_at(self, xy: Sequence[float] | np.ndarray) -> int:
        """Index of the room containing point ``xy`` (raster lookup), or -1."""
        c = int(math.floor((xy[0] - self.room_map_origin[0]) / ROOM_RASTER_RES))
        r = int(math.floor((xy[1] - self.room_map_origin[1]) / ROOM_RASTER_RES))
        if 0 <= r < self.room_map.shape[0] and 0 <= c < self.room_map.shape[1]:
            return int(self.room_map[r, c])
        return -1

    def describe(self) -> dict[str, int | float]:
        """The per-home values a dataset manifest records."""
        return {
            "seed": self.seed,
            "ceiling_m": round(self.ceiling, 4),
            "door_height_m": round(self.door_height, 4),
            "window_sill_m": round(self.sill, 4),
            "window_top_m": round(self.window_top, 4),
            "furniture_boxes": int(self.boxes.shape[0]),
            "lights": int(self.lights.shape[0]),
        }


# home_params layout
HP = {
    name: i
    for i, name in enumerate(
        (
            "ceiling",
            "door_h",
            "sill",
            "top",
            "baseboard_h",
            "bb_r",
            "bb_g",
            "bb_b",
            "frame_r",
            "frame_g",
            "frame_b",
            "wframe_r",
            "wframe_g",
            "wframe_b",
            "ceil_tex",
            "ceil_tint",
            "door_tex",
            "sun_x",
            "sun_y",
            "sun_z",
            "sun_i",
            "daylight",
            "door_tint",
            "fixture_i",
        )
    )
}
# room_params layout
RP = {
    name: i
    for i, name in enumerate(
        (
            "wall_tex",
            "wall_r",
            "wall_g",
            "wall_b",
            "floor_tex",
            "floor_r",
            "floor_g",
            "floor_b",
            "wains_h",
            "wains_tex",
            "amb_r",
            "amb_g",
            "amb_b",
            "floor_rot",
            "pad0",
            "pad1",
        )
    )
}
# openings layout
OPF = {
    name: i
    for i, name in enumerate(
        ("ax", "ay", "ux", "uy", "width", "kind", "curtain", "blind", "cur_r", "cur_g", "cur_b", "horizon")
    )
}


def build_scene(plan: Floorplan, seed: int, conf: RenderConf | None = None) -> Scene:
    """Draw a home's heights, materials, furniture and lights from ``seed``.

    :raises RenderError: on a bad seed.
    """
    from ..config import coerce

    conf = coerce(RenderConf, conf, "render")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise RenderError(f"scene seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([int(seed), 0x5CE4E])
    u = rng.uniform
    if rng.random() < conf.wide_ceiling_prob:
        ceiling = u(*conf.wide_ceiling)
    else:
        ceiling = u(*conf.ceiling_height)
    door_h = min(u(*conf.door_height), ceiling - 0.1)
    top = min(u(*conf.window_top), ceiling - 0.15)
    sill = min(u(*conf.window_sill), top - 0.4)
    caster = RayCaster(plan, max_range=conf.max_range)
    seg = caster.segments
    scene = Scene(plan, int(seed), conf, caster, ceiling, door_h, sill, top)
    scene.edges = np.ascontiguousarray(seg.edges)
    scene.edge_cls = np.ascontiguousarray(seg.edge_class.astype(np.int8))
    scene.openings = _opening_table(plan, rng)
    scene.edge_info = _edge_table(plan, seg)
    scene.doorways = _doorway_table(plan)
    _room_raster(scene)
    scene.op_room = _opening_rooms(scene)

    # ---- materials
    textures: list[np.ndarray] = []
    scales: list[float] = []

    def add(tex: np.ndarray, metres_per_tile: float) -> int:
        textures.append(tex.astype(np.float32))
        scales.append(tex.shape[0] / metres_per_tile)
        return len(textures) - 1

    paint_tex = add(mat.paint(rng), u(2.0, 3.0))
    home_wood = add(mat.wood_planks(rng), u(2.0, 3.2))
    woods = [home_wood] + ([add(mat.wood_planks(rng), u(2.0, 3.2))] if rng.random() < 0.4 else [])
    n_tiles = int(rng.choice([2, 3, 4, 5, 6, 8]))
    floor_tiles = [add(mat.tiles(rng, n=n_tiles), n_tiles * u(0.2, 0.6)) for _ in range(2)]
    carpet_tex = add(mat.carpet(rng), u(0.8, 1.5))
    n_wt = int(rng.choice([6, 8, 10, 12]))
    wall_tile = add(mat.tiles(rng, n=n_wt), n_wt * u(0.1, 0.3))
    base_paint = mat.WALL_PAINTS[rng.choice(len(mat.WALL_PAINTS), p=mat.WALL_PAINT_P)]
    params = np.zeros((len(plan.rooms) + 1, len(RP)), np.float64)
    for ri, room in enumerate(list(plan.rooms) + [None]):
        rtype = room.type if room is not None else "other"
        if rng.random() < 0.65:
            paint = base_paint
        else:
            paint = mat.WALL_PAINTS[rng.choice(len(mat.WALL_PAINTS), p=mat.WALL_PAINT_P)]
        paint = mat.srgb_to_linear(np.clip(paint * u(0.93, 1.03), 0, 1))
        wall_t = paint_tex
        if rtype in ("bedroom", "living_room", "office", "dining_room", "corridor") and rng.random() < 0.12:
            wall_t = add(mat.wallpaper(rng), u(0.8, 2.0))
        if rtype in ("kitchen", "bathroom", "toilet", "laundry"):
            floor_t = floor_tiles[0] if rng.random() < 0.7 else floor_tiles[1]
        elif rtype == "bedroom" and rng.random() < 0.35:
            floor_t = carpet_tex
        elif rtype in ("storage", "balcony"):
            floor_t = floor_tiles[1] if rng.random() < 0.5 else woods[-1]
        else:
            floor_t = woods[0] if rng.random() < 0.8 else woods[-1]
        wains_h = 0.0
        if rtype in ("bathroom", "toilet") and rng.random() < 0.8:
            wains_h = ceiling + 1.0 if rng.random() < 0.4 else u(1.1, 2.0)
        elif rtype == "kitchen" and rng.random() < 0.3:
            wains_h = u(0.9, 1.5)
        params[ri, RP["wall_tex"]] = wall_t
        params[ri, RP["wall_r"] : RP["wall_b"] + 1] = paint
        params[ri, RP["floor_tex"]] = floor_t
        params[ri, RP["floor_r"] : RP["floor_b"] + 1] = u(0.85, 1.1)
        params[ri, RP["wains_h"]] = wains_h
        params[ri, RP["wains_tex"]] = wall_tile
        params[ri, RP["floor_rot"]] = float(rng.integers(2))
    scene.room_params = params

    # furniture textures: one per material
    rng.uniform(0.3, 0.9)  # a wood tone never used; drawn still, so that seeds give the same homes
    fur_tex: list[int] = []
    fur_tint: list[np.ndarray] = []
    for name in MATERIALS:
        tint = np.ones(3)
        if name in ("wood", "wood2"):
            t = add(mat.wood_planks(rng, planks=int(rng.integers(1, 4))), u(0.8, 1.6))
        elif name in ("fabric", "fabric2"):
            t = add(mat.fabric(rng), u(0.3, 0.6))
        elif name == "bedding":
            t = add(
                mat.fabric(
                    rng, base=rng.choice([[0.92, 0.92, 0.9], [0.8, 0.82, 0.86], [0.85, 0.8, 0.72], [0.6, 0.65, 0.7]])
                ),
                0.5,
            )
        elif name == "white":
            t = add(mat.plain(rng, base=np.clip(rng.uniform(0.85, 0.95) + rng.uniform(-0.03, 0.03, 3), 0, 1)), 1.0)
        elif name == "dark":
            t = add(mat.plain(rng, base=[rng.uniform(0.05, 0.2)] * 3), 1.0)
        elif name == "metal":
            t = add(mat.plain(rng, base=[rng.uniform(0.55, 0.8)] * 3, variation=0.05), 0.5)
        elif name == "plant":
            t = add(mat.carpet(rng, base=mat.srgb_to_linear([0.18, 0.35, 0.12])), 0.4)
        elif name == "stone":
            t = add(
                mat.carpet(
                    rng, base=mat.srgb_to_linear(rng.choice([[0.85, 0.85, 0.83], [0.25, 0.25, 0.27], [0.6, 0.55, 0.5]]))
                ),
                1.0,
            )
        elif name == "ceramic":
            t = add(mat.plain(rng, base=[0.95, 0.95, 0.95], variation=0.01), 1.0)
        else:  # door_leaf: set below with the doors
            t = -1
        fur_tex.append(t)
        fur_tint.append(tint)

    # doors, frames, baseboards, ceiling
    hp = np.zeros(len(HP), np.float64)
    hp[HP["ceiling"]], hp[HP["door_h"]], hp[HP["sill"]], hp[HP["top"]] = ceiling, door_h, sill, top
    hp[HP["baseboard_h"]] = u(0.05, 0.12) if rng.random() < 0.9 else 0.0
    white = mat.srgb_to_linear([u(0.88, 0.96)] * 3)
    if rng.random() < 0.65:
        door_tex = add(mat.plain(rng, base=[u(0.86, 0.95)] * 3, variation=0.015), 1.0)
        frame = white
    else:
        door_tex = add(mat.wood_planks(rng, planks=int(rng.integers(1, 3))), u(1.0, 2.2))
        frame = (
            mat.srgb_to_linear(np.clip(mat._WOOD_TONES[rng.integers(len(mat._WOOD_TONES))] * u(0.8, 1.0), 0, 1))
            if rng.random() < 0.5
            else white
        )
    fur_tex[MATERIALS.index("door_leaf")] = door_tex
    bb = white if rng.random() < 0.7 else frame
    hp[HP["bb_r"] : HP["bb_b"] + 1] = bb
    hp[HP["frame_r"] : HP["frame_b"] + 1] = frame
    hp[HP["wframe_r"] : HP["wframe_b"] + 1] = white if rng.random() < 0.8 else mat.srgb_to_linear([0.2] * 3)
    hp[HP["ceil_tex"]] = paint_tex
    hp[HP["ceil_tint"]] = mat.srgb_to_linear(u(0.9, 0.97))
    hp[HP["door_tex"]] = door_tex
    hp[HP["door_tint"]] = 1.0
    daylight = u(0.15, 1.0)
    hp[HP["daylight"]] = daylight
    if rng.random() < conf.sunny_prob * daylight:
        az, el = u(0, 2 * np.pi), math.radians(u(20, 55))
        hp[HP["sun_x"]], hp[HP["sun_y"]] = math.cos(el) * math.cos(az), math.cos(el) * math.sin(az)
        hp[HP["sun_z"]] = math.sin(el)
        hp[HP["sun_i"]] = u(2.0, 5.0) * daylight
    hp[HP["fixture_i"]] = u(2.0, 6.0)
    scene.home_params = hp

    # ---- furniture
    if conf.furniture:
        boxes, footprints = place_furniture(
            plan, rng, ceiling, sill, door_h, conf.furniture_density, conf.open_leaf_prob
        )
    else:
        boxes, footprints = np.zeros((0, 10)), []
    scene.boxes = np.ascontiguousarray(boxes)
    scene.footprints = footprints
    look = np.zeros((boxes.shape[0], 4))
    for b in range(boxes.shape[0]):
        m = int(boxes[b, 8])
        look[b, 0] = fur_tex[m]
        look[b, 1:4] = fur_tint[m] * u(0.9, 1.1)
    scene.box_look = look
    # the photo styles draw from their own stream, after the default draws: RenderConf() homes stay
    srng = np.random.default_rng([int(seed), 0x57E1E])
    _style(scene, conf, srng, add, textures, fur_tex)
    scene.textures = np.ascontiguousarray(np.stack(textures))
    scene.tex_scale = np.asarray(scales, np.float64)

    # ---- lights
    _lights(scene, rng, daylight)
    _style_lights(scene, conf, srng)
    return scene


def _style(
    scene: Scene,
    conf: RenderConf,
    rng: np.random.Generator,
    add: Callable[[np.ndarray, float], int],
    textures: list[np.ndarray],
    fur_tex: list[int],
) -> None:
    """The photo styles' materials, grain and clutter (``RenderConf.material_set``,
    ``texture_grain``, ``clutter_set``), drawn from ``rng`` (the style stream); nothing but the
    bookkeeping (no decor, "default" families) for the default style."""
    scene.decor = np.zeros(scene.boxes.shape[0], bool)
    scene.surface_families = tuple(("default", "default") for _ in range(scene.num_rooms + 1))
    if conf.material_set == "photo":
        _photo_materials(scene, rng, add)
    elif conf.material_set == "heldout":
        _heldout_materials(scene, rng, add)
    if conf.clutter_set != "none" and (conf.clutter_density > 0 or conf.people_prob > 0):
        _add_clutter(scene, conf, rng, add, fur_tex)
    lo, hi = conf.texture_grain
    if hi > 0:
        g = mat.grain_map(rng, rng.uniform(lo, hi))
        for i in range(len(textures)):
            textures[i] = textures[i] * g


#: Surface families -> (texture maker, tile size range in metres, factor): a family's texture
#: tiles every ``factor * uniform(low, high)`` metres (the factor: elements per texture tile).
#: The last entry of a table is the family of any other name.
_TexTable = dict[str, tuple[Callable[[np.random.Generator], np.ndarray], float, float, float]]
_PHOTO_WALL_TEX: _TexTable = {
    "paint": (mat.paint, 2.0, 3.0, 1),
    "plaster": (mat.plaster, 1.5, 3.0, 1),
    "wallpaper": (mat.wallpaper, 0.8, 2.0, 1),
    "patterned_wallpaper": (mat.patterned_wallpaper, 0.8, 1.6, 1),
}
_PHOTO_FLOOR_TEX: _TexTable = {
    "wood": (mat.wood_planks, 2.0, 3.2, 1),
    "laminate": (mat.laminate, 2.5, 4.0, 1),
    "carpet": (mat.carpet, 0.8, 1.5, 1),
}
_HELDOUT_WALL_TEX: _TexTable = {
    "brick": (mat.brick, 0.065, 0.085, 16),
    "concrete": (mat.concrete, 2.0, 4.0, 1),
    "limewash": (mat.limewash, 1.5, 3.0, 1),
    "panelling": (mat.panelling, 1.2, 2.4, 1),
}
_HELDOUT_FLOOR_TEX: _TexTable = {
    "herringbone": (mat.herringbone, 0.7, 1.1, 1),
    "hex_tiles": (mat.hex_tiles, 0.12, 0.25, 6),
    "terrazzo": (mat.terrazzo, 0.8, 1.5, 1),
    "checker": (mat.checker, 0.25, 0.4, 8),
    "concrete": (mat.concrete, 2.0, 4.0, 1),
}


def _texture(add: Callable[[np.ndarray, float], int], rng: np.random.Generator, table: _TexTable, family: str) -> int:
    """Make the texture of ``family`` (``table``'s last family for a name it lacks) and add it."""
    make, low, high, factor = table.get(family, table[next(reversed(table))])
    return add(make(rng), factor * rng.uniform(low, high))


def _photo_materials(scene: Scene, rng: np.random.Generator, add: Callable[[np.ndarray, float], int]) -> None:
    """Material set "photo": per room a wall family of ``materials.PHOTO_WALLS`` and a floor of
    ``PHOTO_FLOORS`` by room type, in the default palette; plaster ceilings."""
    u = rng.uniform
    plan, params = scene.plan, scene.room_params
    families: list[tuple[str, str]] = list(scene.surface_families)
    ceil_t = add(mat.plaster(rng), u(1.5, 3.0))
    scene.home_params[HP["ceil_tex"]] = ceil_t
    for ri in range(params.shape[0]):
        rtype = plan.rooms[ri].type if ri < len(plan.rooms) else "other"
        wf = str(rng.choice(mat.PHOTO_WALLS, p=mat.PHOTO_WALL_P))
        wt = _texture(add, rng, _PHOTO_WALL_TEX, wf)
        paint = mat.WALL_PAINTS[rng.choice(len(mat.WALL_PAINTS), p=mat.WALL_PAINT_P)]
        params[ri, RP["wall_tex"]] = wt
        params[ri, RP["wall_r"] : RP["wall_b"] + 1] = mat.srgb_to_linear(np.clip(paint * u(0.9, 1.03), 0, 1))
        if rtype in ("kitchen", "bathroom", "toilet", "laundry"):
            ff = "tiles"
        elif rtype == "bedroom":
            ff = str(rng.choice(["wood", "carpet", "laminate"], p=[0.45, 0.3, 0.25]))
        else:
            ff = str(rng.choice(["wood", "laminate", "tiles"], p=[0.55, 0.3, 0.15]))
        if ff == "tiles":
            nt = int(rng.choice([2, 3, 4, 6, 8]))
            ft = add(mat.tiles(rng, n=nt), nt * u(0.2, 0.6))
        else:
            ft = _texture(add, rng, _PHOTO_FLOOR_TEX, ff)
        params[ri, RP["floor_tex"]] = ft
        families[ri] = (wf, ff)
    scene.surface_families = tuple(families)


def _heldout_materials(scene: Scene, rng: np.random.Generator, add: Callable[[np.ndarray, float], int]) -> None:
    """Material set "heldout": walls of ``materials.HELDOUT_WALLS`` (bold limewash colours),
    floors of ``HELDOUT_FLOORS``, subway-tiled wet rooms, concrete ceilings in half the homes,
    and another furniture palette; no family in common with "photo"."""
    u = rng.uniform
    plan, params = scene.plan, scene.room_params
    families: list[tuple[str, str]] = list(scene.surface_families)
    if rng.random() < 0.5:
        scene.home_params[HP["ceil_tex"]] = add(mat.concrete(rng), u(2.0, 4.0))
    params[:, RP["wains_tex"]] = add(mat.subway(rng), u(0.6, 1.2))
    for ri in range(params.shape[0]):
        rtype = plan.rooms[ri].type if ri < len(plan.rooms) else "other"
        wf = str(rng.choice(mat.HELDOUT_WALLS, p=mat.HELDOUT_WALL_P))
        wt = _texture(add, rng, _HELDOUT_WALL_TEX, wf)
        tint = np.ones(3)
        if wf == "limewash":
            tint = mat.srgb_to_linear(mat.HELDOUT_PAINTS[int(rng.integers(len(mat.HELDOUT_PAINTS)))])
        params[ri, RP["wall_tex"]] = wt
        params[ri, RP["wall_r"] : RP["wall_b"] + 1] = tint * u(0.9, 1.05)
        if rtype in ("kitchen", "bathroom", "toilet", "laundry"):
            ff = str(rng.choice(["hex_tiles", "checker", "terrazzo"]))
        else:
            ff = str(rng.choice(mat.HELDOUT_FLOORS, p=[0.4, 0.1, 0.2, 0.1, 0.2]))
        ft = _texture(add, rng, _HELDOUT_FLOOR_TEX, ff)
        params[ri, RP["floor_tex"]] = ft
        params[ri, RP["floor_r"] : RP["floor_b"] + 1] = u(0.9, 1.1)
        families[ri] = (wf, ff)
    # another furniture palette: each material its own saturated or dark tint
    tints = mat.HELDOUT_FURNITURE_TINTS
    per_mat = [tints[int(rng.integers(len(tints)))] for _ in MATERIALS]
    for b in range(scene.boxes.shape[0]):
        m = int(scene.boxes[b, 8])
        if MATERIALS[m] in ("wood", "wood2", "fabric", "fabric2", "white", "bedding"):
            scene.box_look[b, 1:4] *= per_mat[m]
    scene.surface_families = tuple(families)


def _add_clutter(
    scene: Scene,
    conf: RenderConf,
    rng: np.random.Generator,
    add: Callable[[np.ndarray, float], int],
    fur_tex: list[int],
) -> None:
    """Clutter (``furniture.place_clutter``) appended to the scene's boxes, with its textures."""
    u = rng.uniform
    c = place_clutter(
        scene.plan,
        rng,
        scene.boxes,
        scene.footprints,
        scene.ceiling,
        scene.sill,
        conf.clutter_set,
        conf.clutter_density,
        conf.people_prob,
    )
    tex = _clutter_textures(rng, add)
    nb = c.boxes.shape[0]
    look = np.zeros((nb, 4))
    art = set(c.art)
    arts: list[int] = []  # at most 12 pictures per home, then repeated (memory)
    for b in range(nb):
        m = int(c.boxes[b, 8])
        name = (MATERIALS + CLUTTER_MATERIALS)[m]
        if b in art:
            if len(arts) < 12:
                arts.append(add(mat.art(rng), float(2 * max(c.boxes[b, 4], c.boxes[b, 7] - c.boxes[b, 6]))))
                look[b, 0] = arts[-1]
            else:
                look[b, 0] = arts[int(rng.integers(len(arts)))]
        elif name in tex:
            look[b, 0] = tex[name]
        else:
            look[b, 0] = fur_tex[m]
        look[b, 1:4] = c.tints[b] * u(0.9, 1.1)
    flat = {M[n] for n in FLAT_DECOR}
    scene.boxes = np.ascontiguousarray(np.concatenate([scene.boxes, c.boxes]))
    scene.box_look = np.concatenate([scene.box_look, look])
    scene.decor = np.concatenate([scene.decor, np.isin(c.boxes[:, 8].astype(int), list(flat))])
    scene.footprints = list(scene.footprints) + c.footprints


def _clutter_textures(rng: np.random.Generator, add: Callable[[np.ndarray, float], int]) -> dict[str, int]:
    """One texture per clutter material (pictures get their own, per frame)."""
    u = rng.uniform
    tex: dict[str, int] = {}
    for name in CLUTTER_MATERIALS:
        if name == "picture":
            continue
        if name == "frame":
            t = add(mat.plain(rng, base=[0.8, 0.8, 0.8], variation=0.02), 1.0)
        elif name == "book":
            t = add(mat.plain(rng, base=[0.6, 0.6, 0.6], variation=0.05), 0.3)
        elif name == "skin":
            t = add(mat.plain(rng, base=[0.75, 0.6, 0.5], variation=0.03), 0.5)
        elif name in ("clothes", "trousers"):
            t = add(mat.fabric(rng, base=mat.srgb_to_linear([0.6, 0.6, 0.6])), u(0.3, 0.6))
        elif name == "pot":
            t = add(mat.plain(rng, base=[0.62, 0.38, 0.26], variation=0.04), 0.5)
        elif name == "vase":
            t = add(mat.plain(rng, base=[0.85, 0.85, 0.82], variation=0.03), 0.5)
        elif name == "cardboard":
            t = add(mat.carpet(rng, base=mat.srgb_to_linear([0.62, 0.48, 0.32])), 1.0)
        elif name == "lampshade":
            t = add(mat.fabric(rng, base=mat.srgb_to_linear([0.95, 0.9, 0.78])), 0.4)
        elif name == "mirror":
            t = add(mat.plain(rng, base=[0.75, 0.8, 0.82], variation=0.12), 2.0)
        else:  # radiator: white fins
            t = add(mat.wallpaper(rng) * mat.srgb_to_linear([0.92, 0.92, 0.9]), 0.6)
        tex[name] = t
    return tex


def _style_lights(scene: Scene, conf: RenderConf, rng: np.random.Generator) -> None:
    """The photo styles' light set (``RenderConf.light_set``) and the tables of their per-view
    lighting: the ambient-occlusion raster and the bounce tints."""
    if conf.light_set == "heldout":
        _heldout_lights(scene, rng)
    if conf.ao_strength > 0:
        scene.ao_map = _ao_map(scene)
    if conf.bounce_strength > 0:
        scene.bounce = _bounce(scene)


def _heldout_lights(scene: Scene, rng: np.random.Generator) -> None:
    """The held-out light set: cool fluorescent ceiling lights, a warm evening sky at the
    windows and a flatter, bluer ambient."""
    lt = scene.lights
    cool = np.array([rng.uniform(0.8, 0.9), rng.uniform(0.95, 1.0), 1.0])
    evening = np.array([1.0, rng.uniform(0.72, 0.85), rng.uniform(0.5, 0.65)])
    for i in range(lt.shape[0]):
        colour = lt[i, 3:6]
        level = float(colour.mean())
        lt[i, 3:6] = (cool if lt[i, 10] > 0 else evening) * level * (1.15 if lt[i, 10] > 0 else 1.0)
    amb = scene.room_params[:, RP["amb_r"] : RP["amb_b"] + 1]
    scene.room_params[:, RP["amb_r"] : RP["amb_b"] + 1] = amb.mean(axis=1, keepdims=True) * cool * 1.2


def _ao_map(scene: Scene) -> np.ndarray:
    """How enclosed each point of the floor is: walls, windows, closed doors and furniture that
    stands on the floor rasterised on the room grid, Gaussian-blurred (sigma 0.18 m)."""
    occ = np.zeros(scene.room_map.shape, np.float32)
    x0, y0 = scene.room_map_origin

    def fill(quad: np.ndarray) -> None:
        pts = (quad - [x0, y0]) / ROOM_RASTER_RES - 0.5
        cv2.fillPoly(occ, [np.round(pts * 16).astype(np.int32).reshape(-1, 1, 2)], 1.0, cv2.LINE_8, 4)

    for quad in scene.caster.segments.pieces:
        fill(np.asarray(quad))
    for b in scene.boxes:
        cx, cy, ux, uy, hx, hy, z0, z1 = b[:8]
        if z0 > 0.1 or z1 < 0.15:
            continue
        ax, ay = np.array([ux, uy]) * hx, np.array([-uy, ux]) * hy
        c = np.array([cx, cy])
        fill(np.array([c - ax - ay, c + ax - ay, c + ax + ay, c - ax + ay]))
    return np.ascontiguousarray(cv2.GaussianBlur(occ, (0, 0), 0.18 / ROOM_RASTER_RES))


def _bounce(scene: Scene) -> np.ndarray:
    """(R + 1, 3) each room's floor colour (mean albedo of its floor texture times its gain),
    divided by its mean: the tint of the light the floor bounces onto walls and ceiling."""
    out = np.ones((scene.room_params.shape[0], 3))
    for ri in range(out.shape[0]):
        t = int(scene.room_params[ri, RP["floor_tex"]])
        c = scene.textures[t].reshape(-1, 3).mean(axis=0) * scene.room_params[ri, RP["floor_r"] : RP["floor_b"] + 1]
        out[ri] = c / max(float(c.mean()), 1e-6)
    return np.clip(out, 0.7, 1.4)


def _opening_table(plan: Floorplan, rng: np.random.Generator) -> np.ndarray:
    """Windows and closed doors, in plan order (index = position in plan.openings): direction,
    width, kind, window dressing (curtain fraction, blind fraction, curtain colour), horizon."""
    t = np.zeros((len(plan.openings), len(OPF)), np.float64)
    for k, o in enumerate(plan.openings):
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        u = (b - a) / np.linalg.norm(b - a)
        t[k, 0:2], t[k, 2:4], t[k, 4] = a, u, np.linalg.norm(b - a)
        t[k, OPF["kind"]] = OP_WINDOW if o.kind == "window" else OP_CLOSED_DOOR
        if o.kind == "window":
            r = rng.random()
            t[k, OPF["curtain"]] = rng.uniform(0.08, 0.3) if r < 0.45 else 0.0
            t[k, OPF["blind"]] = rng.uniform(0.1, 0.6) if 0.45 <= r < 0.7 else 0.0
            t[k, OPF["cur_r"] : OPF["cur_b"] + 1] = mat.srgb_to_linear(
                rng.choice(
                    [[0.92, 0.9, 0.85], [0.8, 0.75, 0.65], [0.6, 0.62, 0.66], [0.85, 0.85, 0.85], [0.5, 0.42, 0.35]]
                )
            )
            t[k, OPF["horizon"]] = rng.uniform(-0.25, 0.05)
    return t


def _edge_table(plan: Floorplan, seg: Segments) -> np.ndarray:
    """(E, 4): unit normal (nx, ny) of each obstacle edge, the opening it belongs to (-1 for a
    wall piece) and 1 where the edge is the end face of a wall at an open doorway (a jamb)."""
    e = seg.edges
    d = e[:, 2:4] - e[:, 0:2]
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    info = np.zeros((e.shape[0], 4))
    info[:, 0], info[:, 1] = -d[:, 1] / length, d[:, 0] / length
    info[:, 2] = -1
    mid = (e[:, 0:2] + e[:, 2:4]) / 2
    for k, o in enumerate(plan.openings):
        w = plan.walls[o.wall]
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([-u[1], u[0]])
        s = (mid - a) @ u
        off = (mid - a) @ n
        inside = (s > -1e-6) & (s < o.width + 1e-6) & (np.abs(off) <= w.thickness / 2 + 1e-6)
        if o.kind == "window" or not o.is_open:
            want = RayClass.WINDOW if o.kind == "window" else RayClass.DOOR
            info[inside & (seg.edge_class == want), 2] = k
        else:
            for end in (a, b):
                near = np.hypot(*(mid - end).T) < 1e-6
                info[near & (seg.edge_class == RayClass.WALL), 3] = 1
    return np.ascontiguousarray(info)


def _doorway_table(plan: Floorplan) -> np.ndarray:
    rows: list[list[float]] = []
    for o in plan.openings:
        if o.kind == "door" and o.is_open:
            a, b = np.asarray(o.a, float), np.asarray(o.b, float)
            u = (b - a) / np.linalg.norm(b - a)
            rows.append(
                [a[0], a[1], u[0], u[1], -u[1], u[0], float(np.linalg.norm(b - a)), plan.walls[o.wall].thickness / 2]
            )
    return np.asarray(rows, np.float64).reshape(-1, 8)


def _room_raster(scene: Scene) -> None:
    plan = scene.plan
    x0, y0, x1, y1 = plan.bounds
    x0, y0 = x0 - 0.5, y0 - 0.5
    w = int(math.ceil((x1 + 0.5 - x0) / ROOM_RASTER_RES))
    h = int(math.ceil((y1 + 0.5 - y0) / ROOM_RASTER_RES))
    out = np.full((h, w), -1, np.int16)
    # larger rooms first, so a small room drawn later wins on shared boundaries
    order = sorted(range(len(plan.rooms)), key=lambda i: -Polygon(plan.rooms[i].polygon).area)
    for i in order:
        pts = (np.asarray(plan.rooms[i].polygon) - [x0, y0]) / ROOM_RASTER_RES - 0.5
        cv2.fillPoly(out, [np.round(pts * 16).astype(np.int32).reshape(-1, 1, 2)], int(i), cv2.LINE_8, 4)
    scene.room_map = out
    scene.room_map_origin = (x0, y0)
    scene.room_types = tuple(r.type for r in plan.rooms)


def _opening_rooms(scene: Scene) -> np.ndarray:
    out = np.full(len(scene.plan.openings), -1, np.int64)
    for k, o in enumerate(scene.plan.openings):
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([-u[1], u[0]])
        for side in (1.0, -1.0):
            r = scene.room_at((a + b) / 2 + n * side * 0.3)
            if r >= 0:
                out[k] = r
                break
    return out


def _lights(scene: Scene, rng: np.random.Generator, daylight: float) -> None:
    """Ceiling lights in each room (some off by day), a soft light inside each window, and the
    ambient term of each room."""
    plan, u = scene.plan, rng.uniform
    R = len(plan.rooms)
    warm = np.array([1.0, u(0.78, 0.95), u(0.55, 0.85)])
    sky = np.array([u(0.85, 0.95), u(0.93, 1.0), 1.0])
    per_room: list[list[list[float]]] = [[] for _ in range(R + 1)]
    night = daylight < 0.4
    for ri, room in enumerate(plan.rooms):
        poly = Polygon(room.polygon)
        area = poly.area
        n = 1 if area < 9 else 2 if area < 20 else int(rng.integers(3, 5))
        on = night or rng.random() < 0.55
        minx, miny, maxx, maxy = poly.bounds
        pts: list[tuple[float, float]] = []
        for _ in range(60):
            if len(pts) >= n:
                break
            p = (
                u(minx + 0.4, maxx - 0.4) if maxx - minx > 0.8 else (minx + maxx) / 2,
                u(miny + 0.4, maxy - 0.4) if maxy - miny > 0.8 else (miny + maxy) / 2,
            )
            from shapely.geometry import Point

            if poly.buffer(-0.3).contains(Point(p)) and all(math.dist(p, q) > 1.2 for q in pts):
                pts.append(p)
        if not pts:
            c = poly.representative_point()
            pts = [(c.x, c.y)]
        for p in pts:
            i = (u(1.2, 2.6) if on else 0.0) * (1 + 0.03 * area / len(pts))
            per_room[ri].append([p[0], p[1], scene.ceiling - 0.03, *(warm * i), 0.0, 0.0, 0.0, ri, 1.0 if on else 0.5])
    # window light: a directional soft source just inside each window
    for o in plan.openings:
        if o.kind != "window":
            continue
        a, b = np.asarray(o.a, float), np.asarray(o.b, float)
        uu = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([-uu[1], uu[0]])
        mid = (a + b) / 2
        for side in (1.0, -1.0):
            q = mid + nrm * side * 0.45
            ri = scene.room_at(q)
            if ri < 0:
                continue
            i = daylight * o.width * u(1.0, 2.0) * (scene.window_top - scene.sill) / 1.2
            per_room[ri].append(
                [q[0], q[1], (scene.sill + scene.window_top) / 2, *(sky * i), *(nrm * side), 0.0, ri, 0.0]
            )
    rows: list[list[float]] = []
    start = [0]
    for ri in range(R + 1):
        rows += per_room[ri]
        start.append(len(rows))
    scene.lights = np.asarray(rows, np.float64).reshape(-1, 11)
    scene.light_start = np.asarray(start, np.int64)
    for ri in range(R + 1):
        nwin = sum(1 for l in per_room[ri] if l[10] == 0.0)
        lit = sum(1 for l in per_room[ri] if l[10] == 1.0)
        amb = 0.06 + 0.12 * daylight * min(nwin, 2) + 0.04 * lit + u(0.0, 0.05)
        tint = sky * daylight * min(nwin, 2) * 0.5 + warm * (0.3 + 0.2 * lit)
        tint = tint / tint.mean()
        scene.room_params[ri, RP["amb_r"] : RP["amb_b"] + 1] = amb * tint
