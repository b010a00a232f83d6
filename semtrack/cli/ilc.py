"""``semtrack import ilc``: an Indoor Location Competition 2.0 phone trace as a recording.

The trace is read by ``semtrack.io.ilc``, dead-reckoned by ``semtrack.sim.pdr`` and written by
``semtrack.io.ilc.write_ilc_recording``: one frame every ``--frame-interval`` seconds from the first
waypoint to the last (and one at every waypoint), the PDR odometry on ``/odom``, the IMU samples on
``/imu``, the waypoints as ``/ground_truth`` on their frames. The ``semtrack`` metadata record says
``odometry=pdr``, ``start=ground_truth`` (an odometry-only replay starts at the first waypoint) and
``start_heading_rad``, the phone's rotation-vector heading at the first frame (East = 0,
counter-clockwise), which ``replay`` uses for dead reckoning alone, never for the filter's start.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from ..errors import SemtrackError


def import_ilc(args: argparse.Namespace, out: Path) -> int:
    """Run ``semtrack import ilc`` (arguments of ``semtrack import``); returns the exit code."""
    from ..floorplan.io import load_floorplan
    from ..io.ilc import ILC_SOURCE, frame_times_ms, read_ilc, write_ilc_recording
    from ..sim.pdr import PdrConf, frames_odometry, pdr_track

    interval = args.frame_interval
    if not (math.isfinite(interval) and 0.01 <= interval <= 5.0):
        raise SemtrackError(f"--frame-interval must be within [0.01, 5] seconds, got {interval}")
    if args.scale is not None:
        raise SemtrackError("--scale applies to floorplans, not to 'import ilc' (the waypoints are metres)")
    for flag in ("floor", "poses", "floor_info"):
        if getattr(args, flag, None) is not None:
            raise SemtrackError(f"--{flag.replace('_', '-')} does not apply to 'import ilc'")
    plan = load_floorplan(args.plan) if args.plan else None
    trace = read_ilc(args.input)
    frame_ms = frame_times_ms(trace, int(round(interval * 1000)))
    t0 = int(frame_ms[0])

    def secs(t_ms: np.ndarray) -> np.ndarray:
        return np.asarray((t_ms - t0) * 1e-3, dtype=np.float64)

    conf = PdrConf()
    acc, rv = trace.accelerometer, trace.rotation_vector
    try:
        track = pdr_track(
            secs(acc.t_ms), acc.values, secs(rv.t_ms), rv.values, conf, start_s=0.0, end_s=float(secs(frame_ms)[-1])
        )
        odometry = frames_odometry(track, secs(frame_ms), conf)
    except SemtrackError as exc:
        raise SemtrackError(f"{args.input}: {exc}") from None
    heading0 = float(track.poses([0.0])[0, 2])
    meta: dict[str, object] = {
        "generator": "semtrack import ilc",
        "odometry": "pdr",
        "start": "ground_truth",
        "start_heading_rad": round(math.remainder(heading0, 2 * math.pi), 6),
        "start_heading_source": conf.heading_source,
        "pdr_conf": json.dumps(dataclasses.asdict(conf)),
        "pdr_steps": len(track.steps.t_s),
        "pdr_distance_m": round(track.distance_m, 3),
        "trace": Path(args.input).name,
        "trace_header": json.dumps(trace.header, ensure_ascii=False),
        "trace_bad_lines": len(trace.bad_lines),
    }
    frames = write_ilc_recording(out, trace, frame_ms, odometry, plan, meta)
    bad = f"; {len(trace.bad_lines)} bad line(s) skipped, first line {trace.bad_lines[0][0]}" if trace.bad_lines else ""
    print(
        f"wrote {out}: {frames} frames from {ILC_SOURCE} trace {Path(args.input).name}: {len(trace.waypoints)} "
        f"waypoints, {len(track.steps.t_s)} steps, {track.distance_m:.1f} m dead-reckoned{bad}"
    )
    return 0
