"""semtrack.floorplan.importers.r2v: real R2V files and built ones, bad input.

R2V tests read only the development folders 00-07 (08, 09, 0a, 0c are held out). The R2V scale
is the importer's default: a typical (median) door is assumed 0.8 m wide.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from builders import R2V_DEV_FOLDERS, R2V_DIR, assert_round_trip, plan_extent, write_text
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers.r2v import DEFAULT_SCALE_M_PER_PX, import_r2v, import_r2v_with_report

R2V_SAMPLE = R2V_DIR / "00" / "bb" / "76fddc7b2adfd0c15c13c79d9571" / "0001.txt"


def dev_r2v_files(every: int = 1) -> list[Path]:
    files = sorted(f for d in R2V_DEV_FOLDERS for f in (R2V_DIR / d).rglob("*.txt"))
    return files[::every]


def test_r2v_sample_walls_doors_rooms_and_flip():
    plan, report = import_r2v_with_report(R2V_SAMPLE)
    assert report.walls == len(plan.walls) >= 20 and all(w.thickness == 0.1 for w in plan.walls)
    assert len(plan.doors) == 9 and report.doors_dropped == 0
    for door in plan.doors:  # on its wall's line, within the wall's extent
        wall = plan.walls[door.wall]
        u = np.subtract(wall.b, wall.a) / wall.length
        for end in (door.a, door.b):
            d = np.subtract(end, wall.a)
            assert abs(d[0] * u[1] - d[1] * u[0]) < 1e-9 and -1e-9 <= d @ u <= wall.length + 1e-9
    types = {r.type for r in plan.rooms}
    assert {"bedroom", "kitchen", "bathroom", "toilet", "balcony", "laundry", "storage"} <= types
    # Image y points down: the restroom (image y 85-147) is above the balcony (image y 887-949).
    centre = {r.type: Polygon(r.polygon).centroid.y for r in plan.rooms}
    assert centre["toilet"] > centre["balcony"]
    # The outline is the union of the rooms (one piece here).
    union_area = sum(Polygon(r.polygon).area for r in plan.rooms)
    assert Polygon(plan.outline).area == pytest.approx(union_area, rel=1e-6)
    assert_round_trip(plan)


def test_r2v_dev_sample_imports_and_median_door_is_about_0_8_m():
    widths = []
    for path in dev_r2v_files(every=10):
        plan = import_r2v(path)
        assert plan.rooms and any(r.type != "other" for r in plan.rooms), path
        widths += [d.width for d in plan.doors]
    assert 0.7 < np.median(widths) < 0.9


def test_r2v_scale_overrides_the_default(tmp_path):
    base = import_r2v(R2V_SAMPLE, scale=DEFAULT_SCALE_M_PER_PX)
    double = import_r2v(R2V_SAMPLE, scale=2 * DEFAULT_SCALE_M_PER_PX)
    np.testing.assert_allclose(plan_extent(double), 2 * np.array(plan_extent(base)), rtol=1e-9)


def test_r2v_default_scale_gives_apartment_sized_homes():
    """Scaling each file by its own median door gives plausible apartment areas; one global
    scale does not (the source images have different resolutions)."""
    own, fixed = [], []
    for path in dev_r2v_files(every=25):
        own.append(import_r2v(path).outline_polygon().area)
        fixed.append(import_r2v(path, scale=DEFAULT_SCALE_M_PER_PX).outline_polygon().area)
    own, fixed = np.array(own), np.array(fixed)
    plausible = lambda a: np.mean((a > 20) & (a < 150))  # noqa: E731
    assert plausible(own) >= 0.85
    assert plausible(own) > plausible(fixed)


def r2v_box(extra_rows: str = "") -> str:
    """A 200 x 100 px two-room box with a door in the middle wall and a bedroom label."""
    rows = [
        "0\t0\t200\t0\twall\t1\t1",
        "200\t0\t200\t100\twall\t1\t1",
        "200\t100\t0\t100\twall\t1\t1",
        "0\t100\t0\t0\twall\t1\t1",
        "100\t0\t100\t102\twall\t1\t1",  # overshoots by 2 px
        "100\t30\t100\t75\tdoor\t1\t1",
        "20\t40\t60\t60\tbedroom\t1\t1",
        "120\t40\t160\t60\ttoilet\t1\t1",
    ]
    return "\n".join(rows) + "\n" + extra_rows


def test_r2v_built_file_faces_labels_and_unlabelled_other(tmp_path):
    plan, report = import_r2v_with_report(write_text(tmp_path / "box.txt", r2v_box()))
    assert sorted(r.type for r in plan.rooms) == ["bedroom", "other"]  # the toilet is an icon
    assert report.rooms_unlabelled == 1 and report.doors == 1
    s = DEFAULT_SCALE_M_PER_PX
    door = plan.doors[0]
    assert plan.walls[door.wall].a[0] == pytest.approx(100 * s)
    # The 2 px overshoot is snapped back onto the top wall (image y 100, world y 0 after the flip).
    assert max(max(w.a[1], w.b[1]) for w in plan.walls) == pytest.approx(100 * s)
    assert sorted([door.a[1], door.b[1]]) == pytest.approx([(100 - 75) * s, (100 - 30) * s])
    assert_round_trip(plan)


def test_r2v_door_on_no_wall_is_dropped_and_counted(tmp_path):
    path = write_text(tmp_path / "stray.txt", r2v_box("150\t20\t150\t80\tdoor\t1\t1\n"))
    plan, report = import_r2v_with_report(path)
    assert report.doors_dropped == 1 and len(plan.doors) == 1


def test_r2v_without_walls_is_rejected(tmp_path):
    path = write_text(tmp_path / "nowall.txt", "20\t40\t60\t60\tbedroom\t1\t1\n10\t10\t50\t10\tdoor\t1\t1\n")
    with pytest.raises(FloorplanError, match=r"^r2v: no walls: .*nowall\.txt: the file has no 'wall' rows"):
        import_r2v(path)


def test_r2v_open_walls_are_rejected(tmp_path):
    path = write_text(tmp_path / "open.txt", "0\t0\t100\t0\twall\t1\t1\n0\t0\t0\t100\twall\t1\t1\n")
    with pytest.raises(FloorplanError, match=r"^r2v: no closed rooms: .*open\.txt"):
        import_r2v(path)


def test_r2v_malformed_row_names_the_line(tmp_path):
    path = write_text(tmp_path / "bad.txt", r2v_box("10\tten\t20\t20\twall\t1\t1\n"))
    with pytest.raises(FloorplanError, match=r"^r2v: malformed row: .*bad\.txt: line 9: coordinates"):
        import_r2v(path)
