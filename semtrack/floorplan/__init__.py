"""Floorplans: the model, its JSON format, importers, the procedural generator and rasters."""

from .io import floorplan_from_dict, floorplan_to_dict, load_floorplan, save_floorplan
from .model import Floorplan, Opening, Room, Wall

__all__ = [
    "Floorplan",
    "Opening",
    "Room",
    "Wall",
    "load_floorplan",
    "save_floorplan",
    "floorplan_from_dict",
    "floorplan_to_dict",
]
