"""Draw ``docs/zind_import.png``: both floors of the two-floor ZInD-format home of the tests
(``tests/builders.zind_two_floor_home``), imported right-handed, each with the 40 rays (80 deg)
cast from one panorama's pose (``PANOS``: the primary bedroom's, the first bedroom's).

    .venv/bin/python scripts/zind_figure.py [--png docs/zind_import.png]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

#: The panorama each floor's rays are cast from.
PANOS = ("pano_5", "pano_8")


def main() -> None:
    from builders import zind_two_floor_home
    from semtrack.floorplan.importers.zind import read_zind
    from semtrack.rays.cast import RayCaster, fan_angles
    from semtrack.viz import new_figure, plan_legend_handles, plot_floorplan, plot_rays, ray_legend_handles, save_figure

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", default="docs/zind_import.png", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "zind_data.json"
        path.write_text(json.dumps(zind_two_floor_home()))
        floors = [read_zind(path, floor=k) for k in (1, 2)]
    fig, _ = new_figure((16.0, 5.0))
    fig.clear()
    fig.set_layout_engine("constrained")
    classes = []
    for k, result in enumerate(floors):
        ax = fig.add_subplot(1, 2, k + 1)
        plot_floorplan(result.plan, ax=ax, legend=None)
        (p,) = [q for q in result.poses if q.pano.endswith("/" + PANOS[k])]
        angles = fan_angles(p.heading, 40, np.deg2rad(80))
        hits = RayCaster(result.plan).cast(np.array([[p.x, p.y]]), angles[None])
        plot_rays(ax, (p.x, p.y, p.heading), angles, hits.depth[0], hits.cls[0])
        classes += list(hits.cls[0])
        ax.set_title(f"zind_two_floors/{result.floor}: rays from panorama {p.pano.rsplit('/', 1)[-1]}")
    handles = plan_legend_handles() + ray_legend_handles(classes)
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    save_figure(fig, args.png)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
