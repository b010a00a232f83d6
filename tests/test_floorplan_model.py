"""semtrack.floorplan.model: validation of openings and rooms when a Floorplan is built."""

import pytest

from semtrack.errors import FloorplanError
from semtrack.floorplan import Floorplan, Opening, Room, Wall


def test_opening_must_lie_on_its_wall():
    walls = [Wall((0, 0), (4, 0)), Wall((4, 0), (4, 3))]
    Floorplan(walls, [Opening("door", 0, (1, 0.03), (2, 0.0))])  # within tolerance
    with pytest.raises(FloorplanError, match=r"openings\[0\].b: door end \(5, 0\) is not on walls\[0\]"):
        Floorplan(walls, [Opening("door", 0, (3, 0), (5, 0))])
    with pytest.raises(FloorplanError, match="rooms\\[0\\].polygon: a polygon needs at least 3 points"):
        Floorplan(walls, rooms=[Room(((0, 0), (1, 1)), "kitchen")])
