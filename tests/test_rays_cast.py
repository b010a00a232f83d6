"""semtrack.rays.cast: known rays, the door rule and range, the fast caster against the plain reference."""

import numpy as np
import pytest

from builders import box_floorplan, two_room_floorplan
from semtrack.rays import RayCaster, cast_reference
from semtrack.semantics import RayClass


def test_known_rays_in_a_box():
    caster = RayCaster(box_floorplan(thickness=0.1))
    # From the centre looking +x: the window in the right wall, at 2 m minus half the thickness.
    _, hits = caster.cast_fan((2.0, 1.5, 0.0), 1, 0.0)
    assert hits.depth[0] == pytest.approx(1.95) and hits.cls[0] == RayClass.WINDOW
    # Looking +y: the top wall.
    _, hits = caster.cast_fan((2.0, 1.5, np.pi / 2), 1, 0.0)
    assert hits.depth[0] == pytest.approx(1.45) and hits.cls[0] == RayClass.WALL
    # Looking -y through the open door (x in 1.0..1.8): nothing behind within range -> DOOR at 15 m.
    _, hits = caster.cast_fan((1.4, 1.5, -np.pi / 2), 1, 0.0)
    assert hits.depth[0] == pytest.approx(15.0) and hits.cls[0] == RayClass.DOOR


def test_door_rule_open_closed_and_near_camera():
    plan = two_room_floorplan()
    caster = RayCaster(plan)
    # Through the open interior door (x = 6, y 1.0..1.9) into the kitchen: depth of the far wall.
    _, hits = caster.cast_fan((3.0, 1.45, 0.0), 1, 0.0)
    assert hits.cls[0] == RayClass.DOOR and hits.depth[0] == pytest.approx(9.0 - 0.1 - 3.0)
    # The same doorway crossed only 0.3 m from the camera does not label the ray DOOR.
    _, hits = caster.cast_fan((5.7, 1.45, 0.0), 1, 0.0)
    assert hits.cls[0] == RayClass.WALL and hits.depth[0] == pytest.approx(9.0 - 0.1 - 5.7)
    # The closed entrance (y = 0, x 2.0..2.9) stops the ray as DOOR.
    _, hits = caster.cast_fan((2.45, 2.0, -np.pi / 2), 1, 0.0)
    assert hits.cls[0] == RayClass.DOOR and hits.depth[0] == pytest.approx(2.0 - 0.1)


def test_max_range_gives_unknown():
    caster = RayCaster(two_room_floorplan(), max_range=3.0)
    _, hits = caster.cast_fan((1.0, 2.0, 0.0), 1, 0.0)
    assert hits.depth[0] == 3.0 and hits.cls[0] == RayClass.UNKNOWN


def test_fan_angles_are_centred_on_the_heading():
    caster = RayCaster(box_floorplan())
    angles, hits = caster.cast_fan((2.0, 1.5, 0.3), 9, np.deg2rad(80))
    np.testing.assert_allclose(angles, 0.3 + np.deg2rad(np.linspace(-40, 40, 9)))
    assert hits.depth.shape == (9,)


def _random_rays(plan, n, rng):
    x0, y0, x1, y1 = plan.bounds
    xy = rng.uniform([x0 - 1, y0 - 1], [x1 + 1, y1 + 1], size=(n, 2))
    return xy, rng.uniform(-np.pi, np.pi, size=n)


@pytest.mark.parametrize("bin_size", [0.37, 0.1])
@pytest.mark.parametrize(
    "plan", [box_floorplan(), two_room_floorplan(), box_floorplan(thickness=0.0)], ids=["box", "two-room", "thin-walls"]
)
def test_fast_caster_matches_the_reference(plan, bin_size):
    # 0.1 m bins: a doorway spans several bins and lies many bins before the hit, so the walk
    # must note it in the bins it crosses (the caster tests doorways bin by bin, not all per ray).
    rng = np.random.default_rng(0)
    caster = RayCaster(plan, bin_size=bin_size)
    xy, ang = _random_rays(plan, 2000, rng)
    hits = caster.cast(xy, ang[:, None])
    ref = np.array([cast_reference(caster.segments, p, a) for p, a in zip(xy, ang)])
    np.testing.assert_allclose(hits.depth[:, 0], ref[:, 0], atol=1e-9)
    assert np.mean(hits.cls[:, 0] == ref[:, 1]) == 1.0
