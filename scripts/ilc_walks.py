"""The ILC site1 F1 phone walks: PDR alone against the map-constrained particle filter.

Imports the GeoJSON floor (``--floor-info``), turns each walk into a recording (``semtrack import
ilc``), replays it (``semtrack replay --plan``) and prints a Markdown table of the waypoint errors
(mean / median / p90, metres) of dead reckoning alone and of the filter; draws ``docs/ilc_walk.png``
(the floor, the waypoints, PDR and the filter for every walk). The filter is odometry-only
(``semtrack.track.tracker``): walls as hard constraints, per-particle step-length scale (PDR's
step-length error), the estimate following the odometry and the walls' shift of the belief.

    .venv/bin/python scripts/ilc_walks.py [--out out/ilc] [--png docs/ilc_walk.png] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from semtrack.cli import main


def semtrack(argv: list[str]) -> None:
    if main(argv) != 0:
        raise SystemExit(f"failed: semtrack {' '.join(argv)}")


ILC = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "external" / "ilc2020_site1_F1"


def run(out: Path, seed: int) -> list[dict[str, object]]:
    out.mkdir(parents=True, exist_ok=True)
    floor = out / "floor.json"
    semtrack(
        [
            "import",
            "geojson",
            str(ILC / "geojson_map.json"),
            "--floor-info",
            str(ILC / "floor_info.json"),
            "-o",
            str(floor),
            "--force",
        ]
    )
    rows = []
    for walk in sorted((ILC / "path_data_files").glob("*.txt")):
        rec, rep, m = (out / f"{walk.stem}{s}" for s in (".mcap", ".replay.mcap", ".metrics.json"))
        semtrack(["import", "ilc", str(walk), "-o", str(rec), "--force"])
        semtrack(
            [
                "replay",
                str(rec),
                "--plan",
                str(floor),
                "-o",
                str(rep),
                "--json",
                str(m),
                "--seed",
                str(seed),
                "--no-progress",
                "--force",
                "--tum",
                str(out / f"{walk.stem}."),
            ]
        )
        metrics = json.loads(m.read_text())
        rows.append({"walk": walk.stem, "recording": rec, **metrics, "tum_prefix": out / f"{walk.stem}."})
    return rows


def table(rows: list[dict[str, object]]) -> str:
    lines = [
        "| walk | waypoints | PDR mean | PDR median | PDR p90 | filter mean | filter median | filter p90 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        p, f = r["pdr_waypoint_error_m"], r["waypoint_error_m"]
        assert isinstance(p, dict) and isinstance(f, dict)
        lines.append(
            f"| {r['walk']} | {f['n']} | {p['mean']:.2f} | {p['median']:.2f} | {p['p90']:.2f} | "
            f"{f['mean']:.2f} | {f['median']:.2f} | {f['p90']:.2f} |"
        )
    return "\n".join(lines)


def picture(rows: list[dict[str, object]], floor: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from semtrack.floorplan.io import load_floorplan
    from semtrack.geometry import between, compose
    from semtrack.io.mcap_reader import read_recording

    plan = load_floorplan(floor, max_extent_m=5000)
    fig, axes = plt.subplots(1, len(rows), figsize=(6 * len(rows), 6.5))
    for ax, r in zip(np.atleast_1d(axes), rows):
        rec = read_recording(Path(str(r["recording"])), plan=plan)
        odom = np.array([f.odom_pose for f in rec.frames])
        wp = r["waypoints"]
        assert isinstance(wp, dict)
        dead = compose(np.array(wp["start_pose"]), between(odom[0], odom))
        est = _estimates(Path(str(r["tum_prefix"])))
        gt = np.array([f.ground_truth for f in rec.frames if f.ground_truth is not None])
        for k, w in enumerate(plan.walls):
            ax.plot([w.a[0], w.b[0]], [w.a[1], w.b[1]], color="0.25", lw=0.7, label="wall" if k == 0 else None)
        for k, d in enumerate(plan.doors):
            ax.plot([d.a[0], d.b[0]], [d.a[1], d.b[1]], color="#e6a", lw=1.5, label="door" if k == 0 else None)
        ax.plot(gt[:, 0], gt[:, 1], "o-", color="green", ms=5, lw=1.2, label="waypoints (survey)")
        ax.plot(dead[:, 0], dead[:, 1], "--", color="tab:blue", lw=1.4, label="PDR alone")
        ax.plot(est[:, 0], est[:, 1], "-", color="tab:red", lw=1.6, label="filter (map only)")
        pts = np.vstack([gt[:, :2], dead[:, :2], est[:, :2]])
        lo, hi = pts.min(axis=0) - 6, pts.max(axis=0) + 6
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        p, f = r["pdr_waypoint_error_m"], r["waypoint_error_m"]
        assert isinstance(p, dict) and isinstance(f, dict)
        ax.set_title(f"{r['walk'][-8:]}: mean error PDR {p['mean']:.1f} m, filter {f['mean']:.1f} m", fontsize=10)
        ax.set_xlabel("x [m]")
    np.atleast_1d(axes)[0].set_ylabel("y [m]")
    np.atleast_1d(axes)[0].legend(loc="best", fontsize=8, framealpha=0.9)
    fig.suptitle("ILC 2.0 site1 F1: phone walks, pedestrian dead reckoning vs the map-constrained particle filter")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=90)


def _estimates(prefix: Path) -> np.ndarray:
    """The replay's track (x, y) from its TUM file ``<prefix>estimate.tum``."""
    data = np.loadtxt(f"{prefix}estimate.tum", comments="#", ndmin=2)
    return data[:, 1:3]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/ilc", type=Path)
    ap.add_argument("--png", default="docs/ilc_walk.png", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rows = run(a.out, a.seed)
    print(table(rows))
    picture(rows, a.out / "floor.json", a.png)
    print(f"wrote {a.png}")
