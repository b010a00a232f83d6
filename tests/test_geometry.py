"""semtrack.geometry: the Grid, angles and SE(2) composition, pose interpolation."""

import numpy as np
import pytest

from semtrack.geometry import Grid, between, compose, interpolate_poses, inverse, wrap_angle


def test_grid_round_trip_and_cell_centres():
    g = Grid((-1.0, 2.0), 0.1, (30, 40))
    xy = np.array([[-1.0 + 0.05, 2.0 + 0.05], [2.94, 4.96]])
    ij = g.xy_to_ij(xy)
    assert ij.tolist() == [[0, 0], [29, 39]]
    np.testing.assert_allclose(g.ij_to_xy(ij)[0], xy[0])
    np.testing.assert_allclose(g.ij_to_xy(g.xy_to_ij_float(xy)), xy)
    c = g.cell_centers()
    assert c.shape == (30, 40, 2)
    np.testing.assert_allclose(c[5, 7], [-1.0 + 0.75, 2.0 + 0.55])
    assert Grid.covering((0, 0, 1.0, 0.55), 0.1).shape == (6, 10)


def test_angles_and_se2():
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    a, b = np.array([1.0, 2.0, 0.5]), np.array([-0.3, 4.0, -2.9])
    np.testing.assert_allclose(compose(a, between(a, b)), b, atol=1e-12)
    # Moving forward 1 m at heading 90 deg moves +y in the world.
    np.testing.assert_allclose(compose([0, 0, np.pi / 2], [1, 0, 0]), [0, 1, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(compose(inverse(a), a), [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(compose(b, inverse(a)), compose(b, between(a, [0, 0, 0])), atol=1e-12)


def test_interpolate_poses_short_way_round_and_clamped():
    stamps = np.array([10**18, 10**18 + 1000], dtype=np.int64)  # integer ns far from zero
    poses = np.array([[0.0, 0.0, np.deg2rad(170)], [2.0, 4.0, np.deg2rad(-170)]])
    mid = interpolate_poses(stamps, poses, [10**18 + 500])[0]
    np.testing.assert_allclose(mid[:2], [1.0, 2.0])
    assert abs(wrap_angle(mid[2] - np.pi)) < 1e-9  # through 180 deg, not through 0
    ends = interpolate_poses(stamps, poses, [0, 2 * 10**18])
    np.testing.assert_allclose(ends, poses)
