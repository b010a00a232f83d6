# The photo-like training style of the renderer: per-room textures with grain, clutter and
# people (never in the ground truth), soft ambient occlusion, coloured bounce light, blown-out
# windows with a glow, phone tone curves and sharpening, lens distortion, stronger motion blur
# and JPEG, camera heights 1.0-1.8 m, and a view sampler with ~25 % of rays under 1 m (real
# homes) instead of ~35 %.
# Use:  semtrack dataset make --config photo ...   semtrack train --data render --config photo
# Never mix with heldout.yaml, the held-out style kept out of every training run.
version: 1
render:
  camera_height: [1.0, 1.8]
  wide_height_prob: 0.1
  wide_height: [0.8, 2.0]
  sunny_prob: 0.7
  noise_std: [0.003, 0.02]
  motion_blur_prob: 0.25
  motion_blur_px: [3, 9]
  jpeg_quality: [45, 92]
  blur_sigma: [0.0, 0.6]
  material_set: photo
  texture_grain: [0.03, 0.1]
  clutter_set: photo
  clutter_density: 0.7
  people_prob: 0.15
  ao_strength: 0.6
  bounce_strength: 0.4
  window_gain: [1.0, 6.0]
  lens_distortion: [-0.03, 0.06]
  tone_curve: phone
  tone_contrast: [0.1, 0.5]
  black_lift: [0.0, 0.05]
  saturation: [0.9, 1.35]
  sharpen: [0.0, 0.8]
  bloom: 0.5
  view_mix: [0.66, 0.11, 0.12, 0.11]
  wall_distance: [0.35, 1.3]
