"""Single-frame localisation: observations, the structural-semantic volume, top-K and refinement."""

from ..types import Observation, ray_angles
from .localizer import LocalizationResult, Localizer, LocalizerConf
from .sensor import RayPredictor, SensorFrame, SimulatedSensor

__all__ = [
    "LocalizationResult",
    "Localizer",
    "LocalizerConf",
    "Observation",
    "RayPredictor",
    "SensorFrame",
    "SimulatedSensor",
    "ray_angles",
]
