"""Sequential tracking: histogram and particle filters over the semantic volume, GTSAM smoothing."""

from ..types import Estimate, Odometry

__all__ = ["Estimate", "Odometry"]
