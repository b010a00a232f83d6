"""Importers from other floorplan formats into semtrack's ``Floorplan`` (metres, x right, y up).

Each importer is ``import_<kind>(path, scale=None) -> Floorplan``; ``scale`` overrides the
format's metres per source unit (see each importer). Errors are ``FloorplanError`` messages of
the form ``"<kind>: <reason>: <file>: <detail>"``.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from ...errors import FloorplanError
from ..model import Floorplan
from .geojson import import_geojson
from .r2v import import_r2v
from .rosmap import import_rosmap
from .s3d import import_s3d
from .zind import import_zind

#: Importer by kind, as named on the command line (``semtrack import --kind r2v ...``).
IMPORTERS: dict[str, Callable[[str | os.PathLike[str], float | None], Floorplan]] = {
    "r2v": import_r2v,
    "geojson": import_geojson,
    "zind": import_zind,
    "s3d": import_s3d,
    "rosmap": import_rosmap,
}


def import_plan(kind: str, path: str | os.PathLike[str], scale: float | None = None) -> Floorplan:
    """Import the floorplan file ``path`` of format ``kind`` (a key of ``IMPORTERS``).

    :param scale: metres per source unit, None for the format's default.
    :raises FloorplanError: for an unknown kind or a file the importer rejects.
    """
    importer = IMPORTERS.get(kind)
    if importer is None:
        raise FloorplanError(f"unknown floorplan kind {kind!r}; known kinds: {', '.join(IMPORTERS)}")
    return importer(path, scale)


__all__ = ["IMPORTERS", "import_plan", "import_geojson", "import_r2v", "import_rosmap", "import_s3d", "import_zind"]
