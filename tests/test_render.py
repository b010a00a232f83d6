"""Renderer: geometry against the pinhole model, ground truth against the caster, determinism,
bad input, and the render command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from semtrack.config import ConfigError, coerce
from semtrack.floorplan import Floorplan, Opening, Room, Wall
from semtrack.floorplan.generator import generate_house
from semtrack.render import CameraConf, RenderConf, Renderer, RenderError, View, build_scene, rotation
from semtrack.render import kernels as K
from semtrack.render.reference import render_reference
from semtrack.render.views import ViewSampler

T = 0.1  # wall thickness of the test rooms
EMPTY = RenderConf(furniture=False)


def room(openings=(), size=10.0, inner_wall=None):
    """A size x size room, walls of thickness T; bottom wall (y = 0) is walls[0]."""
    s = size
    walls = [Wall((0, 0), (s, 0), T), Wall((s, 0), (s, s), T), Wall((s, s), (0, s), T), Wall((0, s), (0, 0), T)]
    rooms = [Room(((0, 0), (s, 0), (s, s), (0, s)), "living_room")]
    if inner_wall is not None:
        walls.append(Wall((0, inner_wall), (s, inner_wall), T))
        rooms = [
            Room(((0, 0), (s, 0), (s, inner_wall), (0, inner_wall)), "kitchen"),
            Room(((0, inner_wall), (s, inner_wall), (s, s), (0, s)), "living_room"),
        ]
    return Floorplan(walls, list(openings), rooms, outline=((0, 0), (s, 0), (s, s), (0, s)), name="test-room")


def render(plan, view, conf=EMPTY, seed=0, **kw):
    scene = build_scene(plan, 1, conf)
    s = Renderer(conf).render(scene, view, seed=seed, effects=False, jpeg=False, depth_map=True, class_map=True, **kw)
    return scene, s


def first_row(col: np.ndarray, cls: int) -> int:
    return int(np.flatnonzero(col == cls)[0])


def last_row(col: np.ndarray, cls: int) -> int:
    return int(np.flatnonzero(col == cls)[-1])


def project(points_level: np.ndarray, pitch: float, roll: float, cam: CameraConf):
    """Pixel (u, v) of level-frame points (N, 3): the pinhole model, independently of the kernels."""
    c = points_level @ rotation(pitch, roll)  # R^T p for each row p
    f = cam.focal
    return (cam.width - 1) / 2 + f * c[:, 0] / c[:, 2], (cam.height - 1) / 2 + f * c[:, 1] / c[:, 2]


@pytest.mark.parametrize("h,d", [(1.5, 3.0), (1.6, 1.2), (0.9, 5.0), (2.0, 0.6)])
def test_floor_and_ceiling_lines_of_a_level_camera(h, d):
    plan = room()
    scene, s = render(plan, View(5.0, T / 2 + d, -math.pi / 2, h))
    cam = EMPTY.camera
    f, cy = cam.focal, (cam.height - 1) / 2
    want_floor = cy + f * h / d
    want_ceiling = cy - f * (scene.ceiling - h) / d
    for u in (0, 80, 159, 160, 250, 319):
        col = s.class_map[:, u]
        if want_floor < cam.height - 1:
            assert abs(first_row(col, K.PIX_FLOOR) - want_floor) <= 1.0, (u, want_floor)
        if want_ceiling > 0:
            assert abs(last_row(col, K.PIX_CEILING) - want_ceiling) <= 1.0, (u, want_ceiling)
        walls = np.flatnonzero(col == K.PIX_WALL)
        assert walls.size and walls.min() >= want_ceiling - 1 and walls.max() <= want_floor + 1


@pytest.mark.parametrize("pitch,roll", [(8.0, 0.0), (-12.0, 0.0), (0.0, 6.0), (5.0, -4.0)])
def test_pitch_and_roll_move_the_lines_as_the_pinhole_model_says(pitch, roll):
    h, d = 1.5, 5.0
    scene, s = render(room(), View(5.0, T / 2 + d, -math.pi / 2, h, pitch, roll))
    cam = EMPTY.camera
    # the floor-wall line: level-frame points (X, h, d) (y down); the ceiling line (X, h - C, d)
    X = np.linspace(-6, 6, 4001)
    checked = 0
    for height, cls in ((h, K.PIX_FLOOR), (h - scene.ceiling, K.PIX_CEILING)):
        pu, pv = project(np.stack([X, np.full_like(X, height), np.full_like(X, d)], 1), pitch, roll, cam)
        for u in range(5, cam.width - 5, 15):
            v_line = float(np.interp(u, pu, pv))
            if not 1 < v_line < cam.height - 2:
                continue
            col = s.class_map[:, u]
            got = first_row(col, cls) if cls == K.PIX_FLOOR else last_row(col, cls)
            assert abs(got - v_line) <= 1.0, (u, got, v_line)
            checked += 1
    assert checked >= 10


def test_window_sill_and_lintel_rows():
    plan = room([Opening("window", 0, (4.0, 0.0), (6.0, 0.0))])
    h, d = 1.5, 2.5
    scene, s = render(plan, View(5.0, T / 2 + d, -math.pi / 2, h))
    cam = EMPTY.camera
    f, cy = cam.focal, (cam.height - 1) / 2
    col = s.class_map[:, 160]
    assert abs(last_row(col, K.PIX_WINDOW) - (cy + f * (h - scene.sill) / d)) <= 1.0
    assert abs(first_row(col, K.PIX_WINDOW) - (cy - f * (scene.window_top - h) / d)) <= 1.0
    assert s.classes[20] == 1 and s.classes[19] == 1  # the centre rays see the window


def test_closed_door_rows_and_lintel():
    plan = room([Opening("door", 0, (4.5, 0.0), (5.5, 0.0), False)])
    h, d = 1.6, 4.0
    scene, s = render(plan, View(5.0, T / 2 + d, -math.pi / 2, h))
    f, cy = EMPTY.camera.focal, (EMPTY.camera.height - 1) / 2
    col = s.class_map[:, 160]
    assert abs(first_row(col, K.PIX_DOOR) - (cy - f * (scene.door_height - h) / d)) <= 1.0
    assert abs(last_row(col, K.PIX_DOOR) - (cy + f * h / d)) <= 1.0
    assert s.classes[20] == 2


def test_open_doorway_pixels_are_deeper_than_the_doorway():
    plan = room([Opening("door", 4, (4.5, 4.0), (5.5, 4.0), True)], inner_wall=4.0)
    h, d = 1.5, 2.5
    scene, s = render(plan, View(5.0, 4.0 + d, -math.pi / 2, h))  # in the upper room, facing the door
    cam = EMPTY.camera
    f, cx, cy = cam.focal, (cam.width - 1) / 2, (cam.height - 1) / 2
    face = d - T / 2  # the near face of the doorway
    vs, us = np.mgrid[0 : cam.height, 0 : cam.width]
    x_at_face = 5.0 + (us - cx) / f * face  # where the pixel's ray crosses the doorway's plane
    z_at_face = h - (vs - cy) / f * face
    inside = (np.abs(x_at_face - 5.0) < 0.45) & (z_at_face > 0.05) & (z_at_face < scene.door_height - 0.05)
    dist_face = face * np.sqrt(1 + ((us - cx) / f) ** 2 + ((vs - cy) / f) ** 2)
    assert inside.sum() > 500
    assert np.all(s.depth_map[inside] > dist_face[inside] + 0.05)
    # above the door: the lintel, at the doorway
    above = (
        (np.abs(x_at_face - 5.0) < 0.4) & (z_at_face > scene.door_height + 0.05) & (z_at_face < scene.ceiling - 0.05)
    )
    assert above.sum() > 50 and np.allclose(s.depth_map[above], dist_face[above], rtol=1e-3)
    # the rays through the doorway are DOOR with the depth of the far wall (the door rule)
    assert s.classes[20] == 2 and s.depth[20] > 6.0


def test_ray_i_is_the_depth_at_its_image_column():
    """With W = 40 m (m odd) ray i lies on pixel column m i + (m - 1) / 2; on the horizon row of a
    level camera the per-pixel depth is the plan distance the caster gives."""
    conf = RenderConf(camera=CameraConf(200, 101, 80.0), furniture=False)
    plan = generate_house(5)
    scene = build_scene(plan, 5, conf)
    r = Renderer(conf)
    rng = np.random.default_rng(0)
    sampler = ViewSampler(scene)
    for _ in range(5):
        v, _ = sampler.sample(rng)
        v = View(v.x, v.y, v.yaw, min(1.5, scene.door_height - 0.1))
        s = r.render(scene, v, effects=False, jpeg=False, depth_map=True, class_map=True)
        horizon = s.depth_map[50, 2::5]
        assert horizon.shape == (40,)
        np.testing.assert_allclose(horizon, s.depth, rtol=1e-5)


def test_kernels_agree_with_the_numpy_reference():
    plan = generate_house(2)
    scene = build_scene(plan, 2, EMPTY)
    r = Renderer(EMPTY)
    rng = np.random.default_rng(1)
    sampler = ViewSampler(scene)
    for _ in range(3):
        v, _ = sampler.sample(rng)
        s = r.render(scene, v, effects=False, jpeg=False, depth_map=True, class_map=True)
        img, dm, cm, gd, gc, _ = render_reference(scene, v)
        assert (cm == s.class_map).mean() > 0.999
        np.testing.assert_allclose(dm, s.depth_map, rtol=1e-4)
        np.testing.assert_allclose(gd, s.depth, rtol=1e-5)
        assert (gc == s.classes).all()


def test_furniture_is_drawn_but_not_in_the_ground_truth():
    plan = generate_house(7)
    furnished = build_scene(plan, 7)
    empty = build_scene(plan, 7, EMPTY)
    assert furnished.boxes.shape[0] > 10
    r = Renderer()
    rng = np.random.default_rng(3)
    sampler = ViewSampler(furnished)
    seen = 0
    for _ in range(10):
        v, _ = sampler.sample(rng)
        a = r.render(furnished, v, class_map=True)
        b = r.render(empty, v, class_map=True)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.classes, b.classes)
        seen += int((a.class_map == K.PIX_FURNITURE).any())
        assert not (b.class_map == K.PIX_FURNITURE).any()
        assert ((a.occluded > 0) <= True).all()
    assert seen >= 3


def test_same_seed_same_bytes():
    plan = generate_house(3)
    views = ViewSampler(build_scene(plan, 3))
    v, _ = views.sample(np.random.default_rng(5))
    a = Renderer().render(build_scene(plan, 3), v, seed=11)
    b = Renderer().render(build_scene(plan, 3), v, seed=11)
    c = Renderer().render(build_scene(plan, 3), v, seed=12)
    assert a.jpeg == b.jpeg and np.array_equal(a.image, b.image)
    assert a.jpeg != c.jpeg
    d = Renderer().render(build_scene(plan, 4), v, seed=11)
    assert not np.array_equal(a.image, d.image)  # another home look


def test_view_sampling_includes_close_walls_doorways_and_wide_heights():
    plan = generate_house(6)
    scene = build_scene(plan, 6)
    sampler = ViewSampler(scene)
    rng = np.random.default_rng(0)
    r = Renderer()
    names, depths, heights = [], [], []
    for _ in range(60):
        v, name = sampler.sample(rng)
        names.append(name)
        heights.append(v.height)
        depths.append(r.render(scene, v, jpeg=False).depth)
    depths = np.concatenate(depths)
    assert set(names) == {"room", "wall", "doorway", "small"}
    assert (depths < 1.0).mean() > 0.12
    assert min(heights) < 1.3 and max(heights) > 1.8


def test_bad_input_names_what_is_wrong():
    plan = room()
    scene = build_scene(plan, 0, EMPTY)
    r = Renderer(EMPTY)
    with pytest.raises(RenderError, match="outside the plan"):
        r.render(scene, View(50.0, 5.0, 0.0))
    with pytest.raises(RenderError, match="camera height"):
        r.render(scene, View(5.0, 5.0, 0.0, height=scene.ceiling + 1))
    with pytest.raises(RenderError, match="from a wall"):
        r.render(scene, View(0.0, 5.0, 0.0))
    with pytest.raises(RenderError, match="finite"):
        r.render(scene, View(5.0, float("nan"), 0.0))
    with pytest.raises(ConfigError, match="render.camera.width"):
        coerce(RenderConf, {"camera": {"width": 2}}, "render")
    with pytest.raises(ConfigError, match="unknown key"):
        coerce(RenderConf, {"ceiling": 2.5}, "render")
    with pytest.raises(ConfigError, match="ceiling_height"):
        RenderConf(ceiling_height=(3.0, 2.0))
    with pytest.raises(RenderError, match="seed"):
        build_scene(plan, -1)


def test_intrinsics_are_stored_with_every_image():
    conf = RenderConf(camera=CameraConf(640, 360, 80.0))
    plan = generate_house(1)
    scene = build_scene(plan, 1, conf)
    v, _ = ViewSampler(scene).sample(np.random.default_rng(0))
    s = Renderer(conf).render(scene, v)
    assert s.image.shape == (360, 640, 3)
    assert s.camera["fx"] == pytest.approx(320 / math.tan(math.radians(40)))  # ~381.4, the paper's S3D
    assert s.camera["cx"] == 319.5 and s.camera["cy"] == 179.5
    doc = s.to_json()
    assert doc["camera"]["height_m"] == v.height and len(doc["rays"]) == 40


def test_render_command(tmp_path):
    from semtrack.cli import main
    from semtrack.floorplan.io import save_floorplan

    plan_path = tmp_path / "plan.json"
    save_floorplan(room([Opening("window", 0, (4.0, 0.0), (6.0, 0.0))]), plan_path)
    out, js = tmp_path / "view.png", tmp_path / "rays.json"
    assert (
        main(
            [
                "render",
                str(plan_path),
                "--pose",
                "5",
                "3",
                str(-math.pi / 2),
                "--height",
                "1.5",
                "--size",
                "160x90",
                "--seed",
                "2",
                "-o",
                str(out),
                "--json",
                str(js),
            ]
        )
        == 0
    )
    import cv2

    img = cv2.imread(str(out))
    assert img.shape == (90, 160, 3)
    doc = json.loads(js.read_text())
    assert len(doc["rays"]) == 40 and doc["room_type"] == "living_room"
    assert doc["rays"][20]["class"] == 1 and doc["camera"]["width"] == 160
    assert main(["render", str(plan_path), "--pose", "5", "3", "0", "-o", str(out)]) == 1  # exists, no --force
    assert main(["render", str(plan_path), "--pose", "50", "3", "0", "-o", str(tmp_path / "x.png")]) == 1
