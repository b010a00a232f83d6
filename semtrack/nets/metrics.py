"""Ray metrics: depth error, ray-class accuracy, per-class recall and precision, the confusion
matrix, room-type accuracy. Accumulate with ``RayMetrics.add`` (numpy or torch), read
``summary()``."""

from __future__ import annotations

from typing import Any

import numpy as np

CLASS_NAMES = ("wall", "window", "door", "unknown")


class RayMetrics:
    def __init__(self, num_classes: int = 3, num_rooms: int = 13):
        self.c, self.t = num_classes, num_rooms
        self.rel: list[np.ndarray] = []
        self.abs: list[np.ndarray] = []
        self.true: list[np.ndarray] = []
        self.z: list[np.ndarray] = []  # |log error| / b of rays with a predicted spread
        self.confusion = np.zeros((num_classes, num_classes), np.int64)
        self.room_confusion = np.zeros((num_rooms, num_rooms), np.int64)

    def add(self, depth, depth_true, ray_pred, ray_true, room_pred=None, room_true=None, spread=None) -> None:
        """``spread``: the Laplace scale b of each ray's log depth (for interval coverage)."""
        d, t = (np.asarray(_np(a), np.float64) for a in (depth, depth_true))
        if spread is not None:
            b = np.asarray(_np(spread), np.float64)
            err = np.abs(np.log(np.maximum(t, 1e-3)) - np.log(np.maximum(d, 1e-3)))
            self.z.append((err / np.maximum(b, 1e-9)).ravel())
        self.abs.append(np.abs(d - t).ravel())
        self.rel.append((np.abs(d - t) / np.maximum(t, 1e-6)).ravel())
        self.true.append(t.ravel())
        p, y = (np.asarray(_np(a), np.int64).ravel() for a in (ray_pred, ray_true))
        np.add.at(self.confusion, (y, p), 1)
        if room_pred is not None:
            rp, rt = (np.asarray(_np(a), np.int64).ravel() for a in (room_pred, room_true))
            np.add.at(self.room_confusion, (rt, rp), 1)

    def summary(self) -> dict:
        rel, ab, true = np.concatenate(self.rel), np.concatenate(self.abs), np.concatenate(self.true)
        cm = self.confusion
        tot = cm.sum()
        out: dict[str, Any] = {
            "rays": int(rel.size),
            "depth_median_rel_error": float(np.median(rel)),
            "depth_mean_rel_error": float(rel.mean()),
            "depth_mean_abs_error_m": float(ab.mean()),
            "depth_median_abs_error_m": float(np.median(ab)),
            "depth_within_10pct": float((rel < 0.10).mean()),
            "depth_median_rel_error_by_range": {
                name: float(np.median(rel[m])) if m.any() else None
                for name, m in (("under_1m", true < 1), ("1_to_3m", (true >= 1) & (true < 3)), ("over_3m", true >= 3))
            },
            "ray_accuracy": float(np.trace(cm) / max(tot, 1)),
        }
        if self.z:
            z = np.concatenate(self.z)
            for name, m in (("all", slice(None)), ("under_1m", true < 1), ("over_3m", true >= 3)):
                for p in (50, 90):
                    # Laplace: P(|x| < b c) = 1 - exp(-c), so the p % interval is c = -ln(1 - p)
                    cov = (z[m] < -np.log(1 - p / 100)).mean() if z[m].size else float("nan")
                    out[f"depth_coverage_{p}" + ("" if name == "all" else f"_{name}")] = float(cov)
        for k in range(self.c):
            name = CLASS_NAMES[k]
            out[f"{name}_recall"] = float(cm[k, k] / max(cm[k].sum(), 1))
            out[f"{name}_precision"] = float(cm[k, k] / max(cm[:, k].sum(), 1))
        out["confusion"] = cm.tolist()
        rc = self.room_confusion
        if rc.sum():
            out["room_accuracy"] = float(np.trace(rc) / rc.sum())
            out["room_views"] = int(rc.sum())
        return out


def _np(a):
    if hasattr(a, "detach"):
        return a.detach().cpu().numpy()
    return a


def confusion_table(cm, names=CLASS_NAMES) -> str:
    """A Markdown table of a confusion matrix (rows: truth, columns: prediction)."""
    cm = np.asarray(cm)
    k = cm.shape[0]
    head = "| true \\ predicted | " + " | ".join(names[:k]) + " | recall |"
    lines = [head, "|---" * (k + 2) + "|"]
    for i in range(k):
        lines.append(
            f"| {names[i]} | " + " | ".join(str(int(v)) for v in cm[i]) + f" | {cm[i, i] / max(cm[i].sum(), 1):.3f} |"
        )
    return "\n".join(lines)
