# RRT: single-tree RRT biased towards the goal.
planner_configs:
  RRT:
    type: geometric::RRT
    range: 0.0
    goal_bias: 0.05
    longest_valid_segment_fraction: 0.005
