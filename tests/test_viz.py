"""semtrack.viz: plotting a plan and its rays, and saving the figure."""

import numpy as np

from builders import generated_house
from semtrack.semantics import RayClass


def test_plot_floorplan_rays_and_save(tmp_path):
    import matplotlib.image

    from semtrack.viz import plot_floorplan, plot_rays, save_figure

    plan = generated_house(3)
    ax = plot_floorplan(plan)
    xmin, ymin, xmax, ymax = plan.bounds
    pose = ((xmin + xmax) / 2, (ymin + ymax) / 2, 0.3)
    angles = pose[2] + np.linspace(-np.pi / 3, np.pi / 3, 40)  # world angles
    depths = np.linspace(1.0, 3.0, 40)
    depths[-1] = np.inf  # a ray without a hit
    classes = np.resize([int(c) for c in RayClass], 40)
    assert plot_rays(ax, pose, angles, depths, classes) is ax
    fig = ax.figure
    expected = tuple(int(round(v)) for v in fig.get_size_inches()[::-1] * 120)
    path = save_figure(fig, tmp_path / "plots" / "house.png")
    assert path.stat().st_size > 1000
    assert not list(path.parent.glob(".*.tmp")), "no temporary file is left behind"
    img = matplotlib.image.imread(path)
    # Cropped to the drawing (legend included): a little smaller or larger than the figure.
    assert all(0.5 * e <= got <= 1.3 * e for got, e in zip(img.shape[:2], expected))
    assert np.ptp(img[..., :3].reshape(-1, 3), axis=0).max() > 0.5, "the picture is not a single colour"
