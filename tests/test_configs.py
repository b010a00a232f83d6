"""Presets in configs/ load strictly and build the components they configure; typos raise."""

import pytest

from builders import two_room_floorplan
from semtrack.config import apply_dotlist, from_dict, load_config, preset_names, read_config
from semtrack.errors import ConfigError
from semtrack.localize import LocalizerConf, SimulatedSensor
from semtrack.runs import make_tracker


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_builds_a_tracker_and_localises(name, tmp_path):
    plan = two_room_floorplan()
    tracker = make_tracker(plan, conf=read_config(name), cache_dir=tmp_path)
    obs = SimulatedSensor(plan, "oracle", seed=0).observe((3.0, 2.0, 0.4))
    est = tracker.step(None, obs)
    assert est.pose.shape == (3,)


def test_presets_exist():
    assert {"paper", "particle", "hybrid", "images"} <= set(preset_names())


def test_images_preset_tempers_the_likelihood_more():
    """The networks' rays are noisier than the simulated sensor's: both filters temper more."""
    from semtrack.track.tracker import TrackerConf

    images, default = load_config("images").tracker, TrackerConf()
    assert images.histogram.temperature < default.histogram.temperature
    assert images.particle.temperature < default.particle.temperature
    assert images.method == default.method  # only the temperatures change


def test_paper_preset_refines_heading_only():
    conf = load_config("paper").localizer
    assert conf.fusion == "linear" and conf.refine_xy_steps_m == (0.0,)


def test_typos_and_bad_values_raise():
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(LocalizerConf, apply_dotlist({}, ["w_dpeth=0.5"]))
    with pytest.raises(ConfigError, match="expected a number"):
        from_dict(LocalizerConf, {"w_depth": "lots"})
    with pytest.raises(ConfigError, match="no config file or preset 'nope'"):
        load_config("nope")
    with pytest.raises(ConfigError, match="not of the form"):
        apply_dotlist({}, ["tracker.method"])


def test_preset_version_is_checked(tmp_path):
    bad = tmp_path / "old.yaml"
    bad.write_text("version: 0\ntracker: {method: particle}\n")
    with pytest.raises(ConfigError, match="preset version 0"):
        load_config(bad)
