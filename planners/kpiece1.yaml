# KPIECE1: projection-guided exploration (MoveIt calls it geometric::KPIECE).
planner_configs:
  KPIECE1:
    type: geometric::KPIECE1
    range: 0.0
    goal_bias: 0.05
    border_fraction: 0.9
    failed_expansion_score_factor: 0.5
    min_valid_path_fraction: 0.5
    longest_valid_segment_fraction: 0.005
