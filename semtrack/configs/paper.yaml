# The paper's single-frame choices (Supercharging Floorplan Localization with Semantic Rays,
# ICCV 2025): linear fusion P = 0.6 P_d + 0.4 P_s, class-id L1 semantic score, room mask at
# T_room = 0.8, top-5 with heading-only refinement (+-5 deg). semtrack's defaults differ where
# validation chose better (log-linear fusion, sub-cell position refinement, 30 candidates with
# the best 10 refined through every stage, a cell a candidate at a second heading, the best
# cells' headings swept, the contenders converged): see LocalizerConf.
version: 1
localizer:
  fusion: linear
  semantic_score: l1
  w_depth: 0.6
  use_room_mask: true
  room_threshold: 0.8
  top_k: 5
  min_sep_deg: 180.0
  refine_xy_steps_m: [0.0]
  refine_fine_yaw_deg: []
  refine_keep: [5]
  refine_polish: 0
  refine_converge_m: 0.0
  refine_heading_sweep: 0
