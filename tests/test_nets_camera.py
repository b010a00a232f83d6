"""Photos as users have them (``semtrack.nets.camera``): levelling by gravity, other fields of
view and aspect ratios, EXIF orientation and focal length, errors that name the file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from semtrack.floorplan.generator import generate_house
from semtrack.nets.camera import level_view, read_photo
from semtrack.nets.config import NetConf, NetError
from semtrack.render import Renderer, build_scene
from semtrack.render.config import CameraConf, RenderConf
from semtrack.render.renderer import View
from semtrack.render.views import ViewSampler

CONF = NetConf()


@pytest.fixture(scope="module")
def scene_view():
    plan = generate_house(3)
    scene = build_scene(plan, 3, RenderConf(furniture=False))
    rng = np.random.default_rng(1)
    views = [ViewSampler(scene).sample(rng)[0] for _ in range(5)]
    view = views[4]  # a view with a door and a window in it (texture for the comparisons)
    return scene, View(view.x, view.y, view.yaw, 1.5, 0.0, 0.0)


def _render(scene, view, hfov=80.0, width=320, height=180, pitch=0.0, roll=0.0):
    cam = CameraConf(width=width, height=height, hfov_deg=hfov)
    v = View(view.x, view.y, view.yaw, view.height, pitch, roll)
    return Renderer(RenderConf(furniture=False)).render(scene, v, camera=cam, effects=False, jpeg=False).image


def _err(a: np.ndarray, b: np.ndarray, inner: float = 0.6) -> float:
    """Mean absolute difference over the central ``inner`` part (where both views have pixels),
    each image's mean removed (the renderer's exposure follows the view direction)."""
    h, w = a.shape[:2]
    dy, dx = int(h * (1 - inner) / 2), int(w * (1 - inner) / 2)
    a, b = (x[dy:-dy, dx:-dx].astype(float) for x in (a, b))
    return float(np.abs((a - a.mean((0, 1))) - (b - b.mean((0, 1)))).mean())


def test_levelling_a_tilted_view_gives_the_level_view(scene_view):
    scene, view = scene_view
    level, _ = level_view(_render(scene, view), CONF)
    tilted = _render(scene, view, pitch=8.0, roll=5.0)
    fixed, notes = level_view(tilted, CONF, pitch_deg=8.0, roll_deg=5.0)
    as_is, _ = level_view(tilted, CONF)
    assert fixed.shape == (CONF.input_height, CONF.input_width, 3)
    assert any("levelled" in n for n in notes)
    assert _err(fixed, level) < 0.35 * _err(as_is, level)
    wrong_way, _ = level_view(tilted, CONF, pitch_deg=-8.0, roll_deg=-5.0)
    assert _err(fixed, level) < 0.35 * _err(wrong_way, level)


def test_a_narrower_photo_lands_in_the_middle_of_the_networks_view(scene_view):
    scene, view = scene_view
    wide, _ = level_view(_render(scene, view), CONF)
    photo = _render(scene, view, hfov=60.0, width=400, height=300)  # 4:3, 60 deg
    got, notes = level_view(photo, CONF, hfov_deg=60.0)
    assert any("narrower" in n for n in notes)
    # 60 of 80 deg: the photo covers columns within tan(30)/tan(40) of the half-width
    half = CONF.input_width / 2 * math.tan(math.radians(30)) / math.tan(math.radians(40))
    assert got[:, : int(CONF.input_width / 2 - half) - 1].max() == 0  # left of the photo: black
    assert _err(got, wide, inner=0.5) < 12.0
    assumed, notes2 = level_view(photo, CONF)  # the same photo taken to be 80 deg is wrong
    assert any("assumed" in n for n in notes2)
    assert _err(got, wide, inner=0.5) < 0.5 * _err(assumed, wide, inner=0.5)


def test_a_wider_photo_is_cropped_and_the_network_size_passes_through(scene_view):
    scene, view = scene_view
    net = _render(scene, view, width=160, height=90)
    same, notes = level_view(net, CONF)
    assert np.array_equal(same, net) and notes == ["field of view unknown: assumed the network's 80 deg"]
    wide = _render(scene, view, hfov=100.0, width=640, height=360)
    got, notes = level_view(wide, CONF, hfov_deg=100.0)
    assert any("cropped" in n for n in notes)
    assert _err(got, level_view(_render(scene, view), CONF)[0]) < 12.0


def test_bad_angles_are_refused():
    img = np.zeros((30, 40, 3), np.uint8)
    with pytest.raises(NetError, match="field of view"):
        level_view(img, CONF, hfov_deg=float("nan"))
    with pytest.raises(NetError, match="pitch"):
        level_view(img, CONF, pitch_deg=float("inf"))
    with pytest.raises(NetError, match=r"\(H, W, 3\)"):
        level_view(np.zeros((30, 40)), CONF)


def _jpeg_with_exif(path, image: np.ndarray, orientation: int, f35: int | None) -> None:
    from PIL import Image

    im = Image.fromarray(image)
    exif = Image.Exif()
    exif[0x0112] = orientation
    if f35:
        exif.get_ifd(0x8769)[0xA405] = f35
    im.save(path, exif=exif, quality=95)


def test_read_photo_applies_exif_orientation_and_focal_length(tmp_path):
    stored = np.zeros((300, 400, 3), np.uint8)  # stored landscape, shown portrait (orientation 6)
    stored[:, :40] = 255  # a white band on the stored image's left: the top once rotated 90 deg cw
    _jpeg_with_exif(tmp_path / "p.jpg", stored, 6, 26)
    photo = read_photo(tmp_path / "p.jpg")
    assert photo.image.shape == (400, 300, 3)
    assert photo.image[:30].mean() > 200 and photo.image[-100:].mean() < 30
    # 26 mm equivalent on the long side (400 px): f = 26 / 36 * 400 px; upright width 300 px
    want = math.degrees(2 * math.atan(150 / (26 / 36 * 400)))
    assert photo.hfov_deg == pytest.approx(want, abs=0.01)
    assert any("orientation 6" in n for n in photo.notes)
    _jpeg_with_exif(tmp_path / "q.jpg", stored, 1, None)
    assert read_photo(tmp_path / "q.jpg").hfov_deg is None


def test_read_photo_names_the_file(tmp_path):
    with pytest.raises(NetError, match="nope.jpg: no such file"):
        read_photo(tmp_path / "nope.jpg")
    (tmp_path / "bad.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(NetError, match="bad.jpg: cannot decode"):
        read_photo(tmp_path / "bad.jpg")


@pytest.mark.slow
def test_predict_takes_a_phone_photo_and_says_what_it_did(tmp_path, capsys):
    from semtrack.cli import main

    img = (np.random.default_rng(0).random((480, 640, 3)) * 255).astype(np.uint8)
    _jpeg_with_exif(tmp_path / "phone.jpg", img, 1, 26)
    assert main(["predict", str(tmp_path / "phone.jpg"), "--json", str(tmp_path / "p.json")]) == 0
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["images"][0]["image"].endswith("phone.jpg") and len(doc["images"][0]["rays"]) == 40
    assert any("EXIF" in n for n in doc["images"][0]["view"])
    assert "phone.jpg" in capsys.readouterr().err
