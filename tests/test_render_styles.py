"""Render styles (``RenderConf`` photo-like fields, presets photo.yaml and heldout.yaml):
the defaults render exactly as before, styles load and render, ground truth ignores clutter,
the photo style looks different, the held-out style uses other material families, the photo
view sampler matches real homes' share of short rays, and the new fields are validated."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import cv2
import numpy as np
import pytest

from semtrack.config import ConfigError, from_dict, load_config, to_dict
from semtrack.floorplan.generator import generate_house
from semtrack.render import RENDERER_VERSION, RenderConf, Renderer, RenderError, build_scene
from semtrack.render.config import style_conf
from semtrack.render.views import ViewSampler
from semtrack.types import ray_angles

#: sha256 of ``_digest(RenderConf())`` computed on the renderer before the photo styles existed
#: (commit 6aaa48c): pixels, JPEG bytes, labels, maps, effects and scene arrays of 6 views.
DEFAULT_DIGEST = "5a93453f6a7d4e8b30f5fc7edaeb25e5a8eadd511052d41d90ea8be8f8093dda"


def _digest(conf: RenderConf | None) -> str:
    h = hashlib.sha256()
    r = Renderer(conf)
    for seed in (3, 17):
        scene = build_scene(generate_house(seed), seed, conf)
        for a in ("boxes", "box_look", "room_params", "home_params", "lights", "textures"):
            h.update(np.ascontiguousarray(getattr(scene, a)).tobytes())
        sampler = ViewSampler(scene, conf)
        rng = np.random.default_rng(seed)
        for i in range(3):
            v, name = sampler.sample(rng)
            s = r.render(scene, v, seed=i, depth_map=True, class_map=True)
            h.update(json.dumps([v.to_dict(), name, s.to_json()], sort_keys=True).encode())
            for a in (s.image, s.depth, s.classes, s.occluded, s.depth_map, s.class_map):
                h.update(np.ascontiguousarray(a).tobytes())
            assert s.jpeg is not None
            h.update(s.jpeg)
    return h.hexdigest()


def test_default_conf_renders_exactly_as_before_the_styles():
    assert RENDERER_VERSION == 1
    assert _digest(None) == DEFAULT_DIGEST
    # every field spelt out at its default (through the config layer, as a preset would)
    explicit = from_dict(RenderConf, json.loads(json.dumps(to_dict(RenderConf()))))
    assert explicit == RenderConf()
    assert _digest(explicit) == DEFAULT_DIGEST


def test_style_conf_reads_the_presets_and_styles_render():
    assert style_conf("default") == RenderConf()
    photo, held = style_conf("photo"), style_conf("heldout")
    assert photo == load_config("photo").render and held == load_config("heldout").render
    assert (photo.material_set, photo.clutter_set, photo.tone_curve) == ("photo", "photo", "phone")
    assert (held.material_set, held.clutter_set, held.light_set, held.tone_curve) == (
        "heldout",
        "heldout",
        "heldout",
        "film",
    )
    assert photo.camera.hfov_deg == held.camera.hfov_deg == 80.0  # the networks' rays are tied to it
    with pytest.raises(RenderError, match="unknown render style 'nope'"):
        style_conf("nope")
    plan = generate_house(5)
    for conf in (photo, held):
        scene = build_scene(plan, 5, conf)
        v, _ = ViewSampler(scene).sample(np.random.default_rng(0))
        s = Renderer(conf).render(scene, v, seed=1)
        assert s.image.shape == (180, 320, 3) and s.jpeg and s.depth.shape == (40,)
        assert {"tone_curve", "lens_k1", "saturation", "sharpen", "bloom", "window_gain"} <= set(s.effects)


def _views(scene, n, seed=0):
    sampler = ViewSampler(scene)
    rng = np.random.default_rng(seed)
    return [sampler.sample(rng)[0] for _ in range(n)]


def test_ground_truth_is_the_plans_in_every_style():
    plan = generate_house(8)
    base = build_scene(plan, 8)
    photo = build_scene(plan, 8, style_conf("photo"))
    held = build_scene(plan, 8, style_conf("heldout"))
    # the styles add clutter (and people) that the ground truth must not see
    assert photo.boxes.shape[0] > base.boxes.shape[0] and held.boxes.shape[0] > base.boxes.shape[0]
    furniture_px = {}
    for name, scene in (("default", base), ("photo", photo), ("heldout", held)):
        r = Renderer(scene.conf)
        furniture_px[name] = 0
        for i, v in enumerate(_views(base, 6)):
            s = r.render(scene, v, seed=i, class_map=True)
            ref = Renderer().render(base, v, seed=i)
            np.testing.assert_array_equal(s.depth, ref.depth)
            np.testing.assert_array_equal(s.classes, ref.classes)
            assert s.room_type == ref.room_type
            assert s.class_map is not None
            furniture_px[name] += int((s.class_map == 6).sum())
    assert furniture_px["photo"] > furniture_px["default"]  # the clutter is drawn


def _local_std(img: np.ndarray) -> float:
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
    m = cv2.blur(g, (5, 5))
    return float(np.sqrt(np.maximum(cv2.blur(g * g, (5, 5)) - m * m, 0)).mean())


def test_photo_style_images_differ_measurably_from_default():
    plan = generate_house(21)
    base = build_scene(plan, 21)
    photo = build_scene(plan, 21, style_conf("photo"))
    photo_r = Renderer(photo.conf)
    views = _views(base, 8, seed=3)
    for effects, factor in ((False, 1.3), (True, 1.1)):  # textures and lighting alone; then all
        d = [_local_std(Renderer().render(base, v, seed=i, effects=effects).image) for i, v in enumerate(views)]
        p = [_local_std(photo_r.render(photo, v, seed=i, effects=effects).image) for i, v in enumerate(views)]
        assert np.mean(p) > factor * np.mean(d), (effects, np.mean(p), np.mean(d))
    a = Renderer().render(base, views[0], seed=0, effects=False).image
    b = Renderer(photo.conf).render(photo, views[0], seed=0, effects=False).image
    assert np.abs(a.astype(int) - b).mean() > 5


def test_heldout_style_uses_other_material_families_than_photo():
    photo_f: set[str] = set()
    held_f: set[str] = set()
    for seed in (1, 2, 3):
        plan = generate_house(seed)
        assert {f for pair in build_scene(plan, seed).surface_families for f in pair} == {"default"}
        photo_f |= {f for pair in build_scene(plan, seed, style_conf("photo")).surface_families for f in pair}
        held_f |= {f for pair in build_scene(plan, seed, style_conf("heldout")).surface_families for f in pair}
    assert len(photo_f) >= 4 and len(held_f) >= 4
    assert not photo_f & held_f, photo_f & held_f
    p, h = style_conf("photo"), style_conf("heldout")
    assert p.clutter_set != h.clutter_set and p.tone_curve != h.tone_curve and p.light_set != h.light_set


def _share_under_1m(conf: RenderConf | None, homes=range(200, 208), views=40) -> float:
    rel = ray_angles(40, 80.0)
    depth = []
    for seed in homes:
        scene = build_scene(generate_house(seed), seed, conf)
        sampler = ViewSampler(scene, conf)
        rng = np.random.default_rng([seed, 0x71E3])
        for _ in range(views):
            v, _ = sampler.sample(rng)
            depth.append(scene.caster.cast(np.array([[v.x, v.y]]), (v.yaw + rel)[None]).depth[0])
    return float((np.concatenate(depth) < 1.0).mean())


def test_photo_view_sampler_matches_real_homes_share_of_short_rays():
    # the clutter decides where cameras may stand; the materials do not (left out: faster)
    photo = dataclasses.replace(style_conf("photo"), material_set="default", texture_grain=(0.0, 0.0))
    share = _share_under_1m(photo)
    assert 0.20 <= share <= 0.30, share
    assert _share_under_1m(None) > share + 0.05  # the default keeps its closer views


@pytest.mark.parametrize(
    "key,value,message",
    [
        ("material_set", "marble", "must be one of default, photo, heldout"),
        ("clutter_set", "lots", "must be one of none, photo, heldout"),
        ("light_set", "disco", "must be one of default, heldout"),
        ("tone_curve", "hdr", "must be one of srgb, phone, film"),
        ("texture_grain", (0.0, 0.9), r"must lie in \[0.0, 0.5\]"),
        ("clutter_density", 1.5, r"must be in \[0, 1\]"),
        ("people_prob", -0.1, r"must be in \[0, 1\]"),
        ("ao_strength", 2.0, r"must be in \[0, 1\]"),
        ("bounce_strength", float("nan"), r"must be in \[0, 1\]"),
        ("window_gain", (1.0, 50.0), r"must lie in \[0.1, 20.0\]"),
        ("window_tint", (1.0, 1.0), "expected 3 values"),
        ("lens_distortion", (-0.5, 0.0), r"must lie in \[-0.3, 0.3\]"),
        ("tone_contrast", (0.5, 0.2), "low <= high"),
        ("black_lift", (0.0, 0.5), r"must lie in \[0.0, 0.3\]"),
        ("saturation", (0.5, 4.0), r"must lie in \[0.0, 3.0\]"),
        ("sharpen", (0.0, 5.0), r"must lie in \[0.0, 3.0\]"),
        ("bloom", 3.0, r"must be in \[0, 2\]"),
        ("motion_blur_px", (1, 5), r"must lie in \[3, 31\]"),
        ("view_mix", (0.0, 0.0, 0.0, 0.0), "not all 0"),
        ("view_mix", (1.0, -1.0, 0.5, 0.5), "non-negative"),
        ("wall_distance", (0.0, 1.0), r"must lie in \[0.05, 3.0\]"),
    ],
)
def test_new_fields_reject_out_of_range_values(key, value, message):
    with pytest.raises(ConfigError, match=rf"RenderConf\.{key}: .*{message}"):
        RenderConf(**{key: value})
    with pytest.raises(ConfigError, match=rf"render\.{key}:"):
        load_config(None, [f"render.{key}={json.dumps(list(value) if isinstance(value, tuple) else value)}"])


def test_datasets_record_the_style_and_old_manifests_still_resume(tmp_path):
    from semtrack.render.dataset import DatasetError, make_dataset

    root = tmp_path / "ds"
    make_dataset(root, homes=1, views=1)
    manifest = json.loads((root / "manifest.json").read_text())
    new_fields = ("material_set", "clutter_set", "view_mix", "tone_curve", "bloom")
    for key in new_fields:  # as a dataset made before the styles existed
        del manifest["render"][key]
    (root / "manifest.json").write_text(json.dumps(manifest))
    assert make_dataset(root, homes=1, views=1)["kept_homes"] == 1
    with pytest.raises(DatasetError, match=r"other settings \(render\)"):
        make_dataset(root, homes=1, views=1, conf=style_conf("photo"))
    make_dataset(tmp_path / "photo", homes=1, views=1, conf=style_conf("photo"))
    assert json.loads((tmp_path / "photo" / "manifest.json").read_text())["render"]["material_set"] == "photo"
