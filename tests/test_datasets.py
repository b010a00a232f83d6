"""Readers of real datasets, on small files built from their documented fields."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from builders import s3d_two_rooms
from semtrack.datasets import pano_to_perspective, read_s3d_camera_pose, structured3d_views, zind_views
from semtrack.datasets.common import RealDataError
from semtrack.types import ray_angles


# ----------------------------------------------------------------------------- Structured3D
def s3d_scene(root, pose_line: str):
    """A 4 x 3 m bedroom and a study behind a 100 mm wall with a 0.9 m door at x = 4 m, one
    perspective view with the given camera_pose.txt line and a 128 x 72 image."""

    ann = s3d_two_rooms()
    (root / "annotation_3d.json").write_text(json.dumps(ann))
    view = root / "2D_rendering" / "123" / "perspective" / "full" / "0"
    view.mkdir(parents=True)
    (view / "camera_pose.txt").write_text(pose_line)
    cv2.imwrite(str(view / "rgb_rawlight.png"), np.full((72, 128, 3), 120, np.uint8))
    return root


def test_s3d_camera_pose_fields(tmp_path):
    p = tmp_path / "camera_pose.txt"
    t = (math.cos(math.radians(10)), 0.0, math.sin(math.radians(10)))  # 10 deg up, facing +x
    p.write_text(f"2000 1450 1500 {t[0]} {t[1]} {t[2]} {-t[2]} 0 {t[0]} 0.6981317 0.4194 1\n")
    cam = read_s3d_camera_pose(p)
    assert cam["x"] == 2.0 and cam["y"] == 1.45 and cam["z"] == 1.5
    assert cam["yaw"] == pytest.approx(0.0) and cam["pitch_deg"] == pytest.approx(10.0)
    assert cam["roll_deg"] == pytest.approx(0.0, abs=1e-9) and cam["hfov_deg"] == pytest.approx(80.0, abs=1e-4)
    # roll: the right vector tilted down by 5 degrees (toward (0,0,1) forward... up vector tilted)
    r = math.radians(5)
    p.write_text(f"0 0 1500 1 0 0 0 {-math.sin(r)} {math.cos(r)} 0.6981317 0.4194 1\n")
    assert read_s3d_camera_pose(p)["roll_deg"] == pytest.approx(5.0)
    p.write_text("1 2 3\n")
    with pytest.raises(RealDataError, match="camera_pose.txt: expected"):
        read_s3d_camera_pose(p)


def test_s3d_views_have_ground_truth_from_the_plan(tmp_path):
    root = s3d_scene(tmp_path, "2000 1450 1500 1 0 0 0 0 1 0.6981317 0.4194 1\n")
    (s,) = list(structured3d_views(root))
    assert s.image.shape == (72, 128, 3)
    assert s.room_type == "bedroom" and s.view.height == pytest.approx(1.5)
    assert s.camera["hfov_deg"] == pytest.approx(80.0, abs=1e-4)
    # facing +x from (2, 1.45): the centre rays hit the door at x = 4 (2 m), side rays the wall
    assert s.classes[19] == 2 and s.classes[20] == 2
    assert s.depth[20] == pytest.approx(2.0 / math.cos(ray_angles()[20]), rel=1e-2) or s.depth[20] > 2.0
    assert s.classes[0] == 0 and s.classes[39] == 0


def test_s3d_missing_files_are_named(tmp_path):
    with pytest.raises(RealDataError, match="annotation_3d.json"):
        list(structured3d_views(tmp_path))
    root = s3d_scene(tmp_path, "2000 1450 1500 1 0 0 0 0 1 0.6981317 0.4194 1\n")
    (root / "2D_rendering/123/perspective/full/0/rgb_rawlight.png").unlink()
    with pytest.raises(RealDataError, match="rgb_rawlight.png"):
        list(structured3d_views(root))


# ------------------------------------------------------------------------------------- ZInD
ROTATION = 30.0  # the pano's floor_plan_transformation.rotation, degrees
DOOR_LEFT = 47.0  # the panorama shows the door this far left of its centre column


def zind_home(root):
    """A 6 x 6 m room (ZInD coordinates, 1 m per unit) with a pano at the origin rotated 30 deg,
    and a door that the panorama shows 47 deg left of its centre. By ZInD's documented
    conventions (REFERENCE.md §2) the centre column looks along rotation + 90 deg in ZInD's frame
    read as x right / y up, and a door shown left of centre lies to the right (clockwise) there:
    at rotation + 90 - 47 = 73 deg."""
    ang = math.radians(ROTATION + 90.0 - DOOR_LEFT)
    hit_x = 3.0 / math.tan(ang)  # where that direction meets the wall y = 3
    c, s = math.cos(math.radians(ROTATION)), math.sin(math.radians(ROTATION))
    rot = np.array([[c, s], [-s, c]])  # floor = local @ rot * scale + translation

    def local(pts):
        return (np.asarray(pts, float) @ np.linalg.inv(rot)).tolist()

    verts = local([[-3, -3], [3, -3], [3, 3], [-3, 3]])
    door = local([[hit_x - 0.45, 3], [hit_x + 0.45, 3], [hit_x, 3]])
    pano = {
        "label": "Bedroom",
        "is_primary": True,
        "image_path": "panos/floor_01_partial_room_01_pano_1.jpg",
        "camera_height": 1.0,
        "floor_plan_transformation": {"rotation": ROTATION, "scale": 1.0, "translation": [0.0, 0.0]},
        "layout_complete": {"vertices": verts, "doors": door, "windows": [], "openings": []},
    }
    data = {
        "scale_meters_per_coordinate": {"floor_01": 1.0},
        "merger": {"floor_01": {"complete_room_01": {"partial_room_01": {"pano_1": pano}}}},
    }
    (root / "zind_data.json").write_text(json.dumps(data))
    # the panorama: grey, with a red stripe 47 deg left of the centre column
    Wp, Hp = 720, 360
    img = np.full((Hp, Wp, 3), 128, np.uint8)
    col = Wp / 2 - DOOR_LEFT / 360 * Wp
    img[:, int(col) - 4 : int(col) + 5] = (0, 0, 255)  # BGR red
    (root / "panos").mkdir()
    cv2.imwrite(str(root / "panos" / "floor_01_partial_room_01_pano_1.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 98])
    return root


def test_zind_views_put_the_door_where_the_panorama_shows_it(tmp_path):
    views = list(zind_views(zind_home(tmp_path), headings=8, width=160, height=90))
    assert len(views) == 8
    angles = ray_angles()
    red_seen = 0
    for s in views:
        red = (s.image[45, :, 0] > 180) & (s.image[45, :, 1] < 90)
        cols = np.flatnonzero(red)
        ray_cols = (np.arange(40) + 0.5) * 160 / 40 - 0.5
        if cols.size:
            red_seen += 1
            centre = cols.mean()
            i = int(np.argmin(np.abs(ray_cols - centre)))
            assert s.classes[i] == 2, (s.source if hasattr(s, "source") else s.effects, i, s.classes)
        far = [i for i in range(40) if not cols.size or min(abs(ray_cols[i] - c) for c in cols) > 20]
        # rays far from the red stripe do not see the door (it spans about 10 degrees)
        assert np.mean(s.classes[far] == 0) > 0.6
        assert s.room_type == "bedroom"
    assert red_seen >= 1
    # heading 0 is the panorama's centre column: -(rotation + 90) after the y flip
    assert views[0].view.yaw == pytest.approx(math.radians(-(ROTATION + 90.0)))
    del angles


def test_pano_crop_centre_is_the_pano_centre_column():
    pano = np.zeros((180, 360, 3), np.uint8)
    pano[:, 178:182] = 255
    view = pano_to_perspective(pano, 0.0, 101, 51, 80.0)
    assert view[25, 49:52].min() > 200 and view[25, :40].max() < 30
    left = pano_to_perspective(pano, math.radians(20), 101, 51, 80.0)  # turned left: centre moves right
    assert np.argmax(left[25, :, 0]) > 60


def test_zind_missing_panorama_is_named(tmp_path):
    root = zind_home(tmp_path)
    (root / "panos" / "floor_01_partial_room_01_pano_1.jpg").unlink()
    with pytest.raises(RealDataError, match="pano_1.jpg"):
        list(zind_views(root))
