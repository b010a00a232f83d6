"""Ray casting: exact casting against a plan's segments and the cached per-cell RayBank."""

from .bank import RayBank, build_raybank
from .cast import RayCaster, RayHits, cast_reference

__all__ = ["RayBank", "RayCaster", "RayHits", "build_raybank", "cast_reference"]
