"""Pictures of floorplans and ray fans with matplotlib (Agg, no display needed).

matplotlib is imported inside the functions so that ``import semtrack`` stays light. Figures
made here are plain ``matplotlib.figure.Figure`` objects on an Agg canvas: they never touch
pyplot's global state or the user's interactive backend.
"""

from __future__ import annotations

import io
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .atomic import write_atomic
from .semantics import RayClass

if TYPE_CHECKING:
    from collections.abc import Sequence

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .floorplan.model import Floorplan, Opening

#: Light fill colour per room type (unlisted types get ``_OTHER_FILL``).
ROOM_COLOURS = {
    "living_room": "#fde2b8",
    "kitchen": "#d9f2c4",
    "bedroom": "#cfe0fb",
    "bathroom": "#c8eef0",
    "toilet": "#d8f0ee",
    "dining_room": "#fbe6cf",
    "corridor": "#eeeeee",
    "office": "#e6dcf5",
    "storage": "#e8e2d6",
    "balcony": "#e3f5e0",
    "laundry": "#dff0fa",
    "entrance": "#f3ece1",
    "other": "#f2f2f2",
}
_OTHER_FILL = "#f2f2f2"
WALL_COLOUR = "#3c3c3c"
WINDOW_COLOUR = "#1f6fd1"
OPEN_DOOR_COLOUR = "#e02020"
CLOSED_DOOR_COLOUR = "#7a0a0a"
#: Ray colour per RayClass value.
RAY_COLOURS = {
    int(RayClass.WALL): "#404040",
    int(RayClass.WINDOW): WINDOW_COLOUR,
    int(RayClass.DOOR): OPEN_DOOR_COLOUR,
    int(RayClass.UNKNOWN): "#c8c8c8",
}
#: Line width (points) per metre of wall thickness: a 0.2 m exterior wall draws 4 pt wide.
WALL_POINTS_PER_M = 20.0
#: The narrowest wall drawn (points): walls of thickness 0 are lines, not invisible.
MIN_WALL_POINTS = 1.0
DPI = 120


def new_figure(size_inches: tuple[float, float] = (8.0, 6.0)) -> tuple[Figure, Axes]:
    """A Figure on an Agg canvas with one Axes; returns (fig, ax)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size_inches)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


#: What a ray that ends on each class is called in a legend.
RAY_NAMES = {
    int(RayClass.WALL): "ray to a wall",
    int(RayClass.WINDOW): "ray to a window",
    int(RayClass.DOOR): "ray through a door",
    int(RayClass.UNKNOWN): "ray, no hit",
}


def plan_legend_handles() -> list:
    """The legend entries of a plan drawing: wall, window, open door, closed door."""
    from matplotlib.lines import Line2D

    return [
        Line2D([], [], color=WALL_COLOUR, lw=3, label="wall"),
        Line2D([], [], color=WINDOW_COLOUR, lw=3, label="window"),
        Line2D([], [], color=OPEN_DOOR_COLOUR, lw=2, ls="--", label="open door"),
        Line2D([], [], color=CLOSED_DOOR_COLOUR, lw=3, label="closed door"),
    ]


def ray_legend_handles(classes: ArrayLike | None = None) -> list:
    """The legend entries of a ray fan (only the classes in ``classes``, when given)."""
    from matplotlib.lines import Line2D

    shown = set(RAY_COLOURS) if classes is None else {int(c) for c in np.asarray(classes).ravel()}
    return [
        Line2D([], [], color=RAY_COLOURS[c], lw=1, marker="o", ms=2.5, label=RAY_NAMES[c])
        for c in RAY_COLOURS
        if c in shown
    ]


def plot_floorplan(
    plan: Floorplan, ax: Axes | None = None, show_labels: bool = True, legend: str | None = "outside"
) -> Axes:
    """Draw rooms (filled per type, labelled), walls, windows and doors; returns the Axes.

    Without ``ax`` a new figure sized to the plan's aspect ratio is made (``ax.figure``).
    :param legend: ``outside`` (right of the axes, for a figure of one plan), ``inside`` (in a
        corner of the axes, for a panel among others), or None (the caller draws its own,
        ``plan_legend_handles``).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Polygon as PolygonPatch
    from shapely.geometry import Polygon

    xmin, ymin, xmax, ymax = plan.bounds
    if ax is None:
        aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
        width = 8.0
        # Quarter inches are exact in binary, so the PNG is exactly size * dpi pixels.
        height = math.ceil(float(np.clip(width * aspect * 0.8, 3.0, 12.0) + 0.8) * 4) / 4
        fig, ax = new_figure((width, height))
        fig.subplots_adjust(left=0.08, right=0.84, bottom=0.1, top=0.93)  # room for the legend on the right
    for room in plan.rooms:
        ax.add_patch(
            PolygonPatch(
                room.polygon,
                closed=True,
                facecolor=ROOM_COLOURS.get(room.type, _OTHER_FILL),
                edgecolor="none",
                zorder=1,
            )
        )
        if show_labels:
            p = Polygon(room.polygon).representative_point()
            ax.text(  # above a ray fan (lines 6, hits 7), below the camera (8), on a light box: readable
                p.x,
                p.y,
                room.type.replace("_", " "),
                ha="center",
                va="center",
                fontsize=8,
                color="#333333",
                zorder=7.5,
                bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.75),
            )
    ax.add_collection(
        LineCollection(
            [(w.a, w.b) for w in plan.walls],
            colors=WALL_COLOUR,
            # a wall of thickness 0 (an importer's room-side edge) still shows, as a thin line
            linewidths=[max(w.thickness * WALL_POINTS_PER_M, MIN_WALL_POINTS) for w in plan.walls],
            capstyle="projecting",
            zorder=2,
        )
    )
    # Openings are drawn over their walls, a little thinner so the wall still frames them.
    styles = {
        "window": dict(colors=WINDOW_COLOUR, linestyles="solid"),
        "open_door": dict(colors=OPEN_DOOR_COLOUR, linestyles="dashed"),
        "closed_door": dict(colors=CLOSED_DOOR_COLOUR, linestyles="solid"),
    }
    for key, style in styles.items():
        ops = [o for o in plan.openings if _opening_key(o) == key]
        if ops:
            widths = [max(plan.walls[o.wall].thickness * WALL_POINTS_PER_M * 0.8, 1.5) for o in ops]
            ax.add_collection(
                LineCollection([(o.a, o.b) for o in ops], linewidths=widths, capstyle="butt", zorder=3, **style)
            )
    pad = 0.3
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if plan.name:
        ax.set_title(plan.name, fontsize=10)
    if legend == "outside":
        ax.legend(
            handles=plan_legend_handles(), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False
        )
    elif legend == "inside":
        ax.legend(handles=plan_legend_handles(), loc="best", fontsize=7, framealpha=0.85)
    return ax


def _opening_key(o: Opening) -> str:
    if o.kind == "window":
        return "window"
    return "open_door" if o.is_open else "closed_door"


def plot_rays(
    ax: Axes,
    pose_xyyaw: Sequence[float] | np.ndarray,
    angles_rad: ArrayLike,
    depths_m: ArrayLike,
    classes: ArrayLike,
    arrow_length_m: float = 0.5,
) -> Axes:
    """Draw a fan of rays from a pose, coloured by RayClass, and the pose as an arrow.

    :param pose_xyyaw: (x, y, yaw) of the camera, metres and radians.
    :param angles_rad: absolute world angles of the rays (as ``RayCaster.cast`` and ``cast_fan``
        take and return them), radians counter-clockwise from +x, shape (N,).
    :param depths_m: ray lengths, shape (N,); non-finite depths (no hit) are drawn as long as
        the longest finite ray, in the UNKNOWN colour.
    :param classes: RayClass value per ray, shape (N,).
    """
    from matplotlib.collections import LineCollection

    x, y, yaw = (float(v) for v in pose_xyyaw)
    angles = np.asarray(angles_rad, dtype=np.float64).ravel()
    depths = np.asarray(depths_m, dtype=np.float64).ravel()
    cls = np.asarray(classes).astype(np.int64).ravel()
    if not (angles.shape == depths.shape == cls.shape):
        raise ValueError(
            f"angles, depths and classes must have one entry per ray, got shapes "
            f"{angles.shape}, {depths.shape}, {cls.shape}"
        )
    finite = np.isfinite(depths)
    fallback = float(depths[finite].max()) if finite.any() else 1.0
    lengths = np.where(finite, depths, fallback)
    cls = np.where(finite, cls, int(RayClass.UNKNOWN))
    ends = np.stack([x + lengths * np.cos(angles), y + lengths * np.sin(angles)], axis=-1)
    segments = [((x, y), (float(ex), float(ey))) for ex, ey in ends]
    colours = [RAY_COLOURS.get(int(c), RAY_COLOURS[int(RayClass.UNKNOWN)]) for c in cls]
    ax.add_collection(LineCollection(segments, colors=colours, linewidths=0.8, alpha=0.9, zorder=6))
    hit = cls != int(RayClass.UNKNOWN)
    if hit.any():
        ax.scatter(ends[hit, 0], ends[hit, 1], s=6, c=[colours[i] for i in np.flatnonzero(hit)], zorder=7, linewidths=0)
    ax.annotate(
        "",
        xy=(x + arrow_length_m * math.cos(yaw), y + arrow_length_m * math.sin(yaw)),
        xytext=(x, y),
        arrowprops=dict(arrowstyle="-|>", color="#000000", lw=1.8, mutation_scale=14),
        zorder=8,
    )
    ax.plot([x], [y], marker="o", color="#000000", markersize=4, zorder=8)
    return ax


def save_plan_figure(
    plan: Floorplan,
    path: str | Path,
    pose: Sequence[float] | np.ndarray | None = None,
    angles_rad: ArrayLike | None = None,
    title: str | None = None,
) -> Path:
    """Draw a plan and, with ``pose`` (x, y, yaw), the rays cast from it at the absolute
    ``angles_rad`` (R,), then save it as PNG (atomically)."""
    ax = plot_floorplan(plan)
    if pose is not None:
        from .rays.cast import RayCaster

        angles = np.asarray(angles_rad, dtype=np.float64)
        hits = RayCaster(plan).cast(np.asarray(pose, dtype=np.float64)[None, :2], angles[None])
        plot_rays(ax, pose, angles, hits.depth[0], hits.cls[0])
        handles = plan_legend_handles() + ray_legend_handles(hits.cls[0])  # the fan's colours too
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    if title:
        ax.set_title(title)
    fig = ax.get_figure(root=True)
    assert fig is not None  # plot_floorplan's axes are on a figure
    return save_figure(fig, path)


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Save a figure as PNG atomically (temporary file in the same folder + rename), then close it."""
    path = Path(path)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.1)  # keeps the outside legend
    finally:
        _close(fig)
    write_atomic(path, buf.getvalue())
    return path


def _close(fig: Figure) -> None:
    """Release a figure: pyplot keeps a reference to its own figures, ours are freed with the object."""
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None:
        pyplot.close(fig)


def save_camera_walk_figure(
    plan: Floorplan,
    path: str | Path,
    truth: np.ndarray,
    estimate: np.ndarray,
    frames: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    title: str | None = None,
    rays: str = "predicted",
) -> Path:
    """A walk tracked from images: the plan with the true and estimated tracks (left), and a few
    camera frames (right), each with its depth rays drawn under it as bars coloured by their
    class, titled ``rays`` (``predicted``: the networks' rays and most likely classes; ``true``:
    the ground truth's), with one class legend. ``frames``: (image (H, W, 3) RGB, depth (R,),
    labels (R,))."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    n = max(1, len(frames))
    xmin, ymin, xmax, ymax = plan.bounds
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    # the frames set the height; the plan's column is as wide as fills that height (no white
    # bands above and below the plan), the frames' column 6 inches
    height = 1.45 * n + 0.9
    plan_width = float(np.clip((height - 1.1) / max(aspect, 1e-9), 4.0, 10.0))
    fig = Figure(figsize=(plan_width + 6.0, height), layout="constrained")
    grid = fig.add_gridspec(2 * n, 2, width_ratios=(plan_width, 6.0), height_ratios=[2.6, 1] * n)
    ax = fig.add_subplot(grid[:, 0])
    plot_floorplan(plan, ax=ax, show_labels=False, legend=None)
    ax.plot(truth[:, 0], truth[:, 1], "k-", lw=2, label="ground truth")
    ax.plot(estimate[:, 0], estimate[:, 1], "--", color="#d62728", lw=1.4, label="tracked from images")
    ax.plot(*truth[0, :2], "ko", label="start")
    ax.set_aspect("equal")
    ax.legend(
        handles=ax.get_legend_handles_labels()[0] + plan_legend_handles(), loc="best", fontsize=7, framealpha=0.85
    )
    if title:
        ax.set_title(title)
    colours = {0: "#8c8c8c", 1: "#3a7fd5", 2: "#d64a3a"}
    names = {0: "wall", 1: "window", 2: "door"}
    for k, (image, depth, labels) in enumerate(frames):
        a = fig.add_subplot(grid[2 * k, 1])
        a.imshow(image, aspect="auto")
        a.set_xticks([])
        a.set_yticks([])
        b = fig.add_subplot(grid[2 * k + 1, 1])
        b.bar(np.arange(len(depth)), depth, color=[colours.get(int(c), "#000000") for c in labels], width=0.85)
        b.set_xlim(-0.5, len(depth) - 0.5)
        b.set_xticks([])
        b.set_ylabel("depth m", fontsize=7)
        b.tick_params(labelsize=6)
        b.set_title(f"{rays} rays, left to right", fontsize=7, loc="left", pad=2)
    patches = [Patch(color=colours[c], label=f"{rays} ray: {names[c]}") for c in names]
    fig.legend(handles=patches, loc="outside upper right", ncol=3, fontsize=8, frameon=False)
    return save_figure(fig, path)
