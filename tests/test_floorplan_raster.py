"""semtrack.floorplan.raster: the semantic raster, inside, room-type and free-space masks."""

from builders import two_room_floorplan
from semtrack.floorplan.raster import FREE, free_space_mask, inside_mask, rasterize_semantics, room_type_masks
from semtrack.geometry import Grid
from semtrack.semantics import ROOM_INDEX, RayClass


def test_semantic_raster_classes_and_masks():
    plan = two_room_floorplan()
    g = Grid.covering(plan.bounds, 0.05, margin=0.1)
    r = rasterize_semantics(plan, g)

    def at(x, y):
        return r[tuple(g.xy_to_ij([x, y]))]

    assert at(3.0, 2.0) == FREE
    assert at(1.0, 0.0) == RayClass.WALL
    assert at(3.5, 4.0) == RayClass.WINDOW
    assert at(2.45, 0.0) == RayClass.DOOR  # closed entrance
    assert at(6.0, 1.45) == FREE  # open interior doorway
    assert at(9.0, 2.9) == RayClass.WINDOW
    inside = inside_mask(plan, g)
    assert inside[tuple(g.xy_to_ij([4, 2]))] and not inside[tuple(g.xy_to_ij([-0.2, 2]))]
    rooms = room_type_masks(plan, g)
    assert rooms[ROOM_INDEX["kitchen"]][tuple(g.xy_to_ij([7.5, 2]))]
    assert not rooms[ROOM_INDEX["kitchen"]][tuple(g.xy_to_ij([3, 2]))]
    free = free_space_mask(plan, g, clearance=0.3)
    assert free[tuple(g.xy_to_ij([3, 2]))] and not free[tuple(g.xy_to_ij([3, 0.3]))]
