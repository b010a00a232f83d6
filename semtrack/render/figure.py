"""The README's pictures of the renderer: 12 views from 3 generated homes, each with its
ground-truth rays drawn under it (depth as bars coloured by class; a dot marks rays whose wall
furniture hides); and the same views in the three render styles (default, photo, held-out).

    python -m semtrack.render.figure docs/renders.png
    python -m semtrack.render.figure --styles docs/renders_styles.png
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .renderer import Sample

CLASS_COLOURS = ("#8c8c8c", "#3d7fd9", "#d9483d", "#000000")
CLASS_NAMES = ("wall", "window", "door", "unknown")


def save_render_figure(
    path: str | os.PathLike[str], homes: Sequence[int] = (11, 23, 42), views_per_home: int = 4, seed: int = 0
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from ..floorplan.generator import generate_house
    from .renderer import Renderer
    from .scene import build_scene
    from .views import ViewSampler

    renderer = Renderer()
    samples: list[tuple[Sample, str]] = []
    for h in homes:
        scene = build_scene(generate_house(h), h)
        sampler = ViewSampler(scene)
        rng = np.random.default_rng([seed, h])
        wanted = ["room", "wall", "doorway", "room"]
        got: list[tuple[Sample, str]] = []
        while len(got) < views_per_home:
            v, name = sampler.sample(rng)
            if name == wanted[len(got) % len(wanted)]:
                got.append((renderer.render(scene, v, seed=len(samples) + len(got)), name))
        samples += got
    cols = 4
    rows = (len(samples) + cols - 1) // cols
    fig = plt.figure(figsize=(cols * 3.6, rows * 3.0), dpi=110)
    grid = fig.add_gridspec(rows * 2, cols, height_ratios=[3, 1.1] * rows, hspace=0.28, wspace=0.06)
    import cv2

    for k, (s, name) in enumerate(samples):
        r, c = divmod(k, cols)
        ax = fig.add_subplot(grid[2 * r, c])
        assert s.jpeg is not None  # rendered with jpeg=True
        img = np.asarray(cv2.imdecode(np.frombuffer(s.jpeg, np.uint8), cv2.IMREAD_COLOR))[..., ::-1]
        ax.imshow(img)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{s.room_type}, {name} view, h {s.view.height:.2f} m", fontsize=8)
        bx = fig.add_subplot(grid[2 * r + 1, c])
        x = np.arange(40)
        bx.bar(x, s.depth, width=0.85, color=[CLASS_COLOURS[int(q)] for q in s.classes])
        occ = np.flatnonzero(s.occluded > 0)
        bx.plot(occ, np.full(occ.size, -0.35), "k.", markersize=2.5)
        bx.set_xlim(-0.6, 39.6)
        top = max(2.0, float(np.ceil(s.depth.max())))
        bx.set_ylim(-0.7, top)
        bx.set_yticks([0, top])
        bx.tick_params(labelsize=6)
        bx.set_xticks([])
        if c == 0:
            bx.set_ylabel("depth m", fontsize=6)
    fig.legend(
        handles=[Patch(color=col, label=n) for col, n in zip(CLASS_COLOURS[:3], CLASS_NAMES[:3])],
        loc="lower center",
        ncol=3,
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    fig.suptitle(
        "semtrack renders (320x180, 80° HFOV) with their 40 ground-truth rays "
        "(ray 0 = left column; dots: furniture in front of the wall)",
        fontsize=9,
    )
    from ..atomic import AtomicOutput

    with AtomicOutput(path) as out:
        fig.savefig(out.stream, format="png", bbox_inches="tight")
    plt.close(fig)


def save_style_figure(
    path: str | os.PathLike[str],
    homes: Sequence[tuple[int, str]] = ((11, "room"), (42, "room"), (5, "doorway"), (30, "room"), (23, "room")),
    seed: int = 0,
) -> None:
    """The same views (drawn by the photo style's sampler, one per (home, strategy)) rendered in
    each style of ``config.STYLES``: one row per style, one column per view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..floorplan.generator import generate_house
    from ..types import ray_angles
    from .config import STYLES, style_conf
    from .renderer import Renderer
    from .scene import build_scene
    from .views import ViewSampler

    confs = {name: style_conf(name) for name in STYLES}
    columns: list[dict[str, np.ndarray]] = []
    titles: list[str] = []
    for k, (h, wanted) in enumerate(homes):
        plan = generate_house(h)
        scenes = {name: build_scene(plan, h, c) for name, c in confs.items()}
        sampler = ViewSampler(scenes["photo"])
        rng = np.random.default_rng([seed, h])
        rel = ray_angles(40, confs["default"].camera.hfov_deg)
        while True:  # a view that shows a room, not a wall a metre away
            v, got = sampler.sample(rng)
            depth = scenes["default"].caster.cast(np.array([[v.x, v.y]]), (v.yaw + rel)[None]).depth[0]
            if got == wanted and float(np.median(depth)) > 2.2:
                break
        columns.append({name: Renderer(c).render(scenes[name], v, seed=k).image for name, c in confs.items()})
        room = scenes["default"].room_at((v.x, v.y))
        rtype = scenes["default"].room_types[room] if room >= 0 else "other"
        titles.append(f"home {h}, {rtype}, h {v.height:.2f} m")
    labels = {
        "default": "default\n(RenderConf())",
        "photo": "photo\n(training)",
        "heldout": "held-out\n(never trained on)",
    }
    fig, axes = plt.subplots(len(STYLES), len(columns), figsize=(len(columns) * 3.3, len(STYLES) * 2.0), dpi=110)
    for c, col in enumerate(columns):
        for r, name in enumerate(STYLES):
            ax = axes[r, c]
            ax.imshow(col[name])
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(titles[c], fontsize=8)
            if c == 0:
                ax.set_ylabel(labels.get(name, name), fontsize=8)
    fig.suptitle(
        "The same views in the three render styles (320x180, 80° HFOV; identical ground-truth rays): "
        "photo = --config photo, held-out = --config heldout",
        fontsize=9,
    )
    fig.subplots_adjust(wspace=0.03, hspace=0.04, top=0.9)
    from ..atomic import AtomicOutput

    with AtomicOutput(path) as out:
        fig.savefig(out.stream, format="png", bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":  # pragma: no cover
    args = sys.argv[1:]
    if args[:1] == ["--styles"]:
        save_style_figure(args[1] if len(args) > 1 else "docs/renders_styles.png")
    else:
        save_render_figure(args[0] if args else "docs/renders.png")
