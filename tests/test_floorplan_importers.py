"""semtrack.floorplan.importers: import_plan for every kind (missing files, invalid JSON, unknown kinds).
Each importer has its own module, test_floorplan_importers_<kind>.py."""

from __future__ import annotations

import pytest

from builders import write_text
from semtrack.errors import FloorplanError
from semtrack.floorplan.importers import IMPORTERS, import_plan


@pytest.mark.parametrize("kind", sorted(IMPORTERS))
def test_missing_file(kind, tmp_path):
    with pytest.raises(FloorplanError, match=rf"^{kind}: cannot read: .*nothing\.json: no such file"):
        import_plan(kind, tmp_path / "nothing.json")


@pytest.mark.parametrize("kind", ["geojson", "s3d", "zind"])
def test_invalid_json(kind, tmp_path):
    path = write_text(tmp_path / "broken.json", '{"merger": {')
    with pytest.raises(FloorplanError, match=rf"^{kind}: invalid JSON: .*broken\.json: line 1, column 13"):
        import_plan(kind, path)


def test_unknown_kind():
    with pytest.raises(FloorplanError, match=r"unknown floorplan kind 'dxf'; known kinds: r2v, geojson"):
        import_plan("dxf", "plan.dxf")
