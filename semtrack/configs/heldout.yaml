# The HELD-OUT render style: "a different camera in a different building", kept out of every
# training run so that it measures domain shift. NEVER train, tune or select models on it.
# Different families from photo.yaml, not only other numbers: material_set heldout (brick,
# concrete, limewash in bold colours, panelling, herringbone, hexagon tiles, terrazzo,
# checker), clutter_set heldout (mirrors, clocks, floor lamps, boxes, radiators, coat racks),
# light_set heldout (cool fluorescent lights, evening sky), a film-like tone curve with lifted
# blacks and low saturation, a stronger glow, no sharpening, stronger barrel distortion, more
# noise and vignetting, lower JPEG.
# Use:  semtrack dataset make --config heldout -o data/heldout ...   (evaluation only)
version: 1
render:
  camera_height: [1.2, 1.65]
  wide_height_prob: 0.1
  wide_height: [0.9, 1.9]
  sunny_prob: 0.3
  white_balance_jitter: [-0.2, 0.2]
  noise_std: [0.008, 0.03]
  shot_noise: [0.01, 0.04]
  blur_sigma: [0.3, 1.3]
  motion_blur_prob: 0.15
  motion_blur_px: [5, 11]
  jpeg_quality: [35, 80]
  vignetting: [0.2, 0.5]
  material_set: heldout
  texture_grain: [0.04, 0.12]
  clutter_set: heldout
  clutter_density: 0.7
  people_prob: 0.1
  light_set: heldout
  ao_strength: 0.4
  bounce_strength: 0.6
  window_gain: [2.0, 10.0]
  window_tint: [1.0, 0.9, 0.75]
  lens_distortion: [0.06, 0.14]
  tone_curve: film
  tone_contrast: [0.3, 0.6]
  black_lift: [0.04, 0.1]
  saturation: [0.6, 0.95]
  bloom: 1.0
  view_mix: [0.66, 0.11, 0.12, 0.11]
  wall_distance: [0.35, 1.3]
