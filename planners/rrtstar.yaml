# RRTstar: asymptotically optimal RRT (path length); keeps improving until the time runs out.
planner_configs:
  RRTstar:
    type: geometric::RRTstar
    range: 0.0
    goal_bias: 0.05
    delay_collision_checking: 1
    longest_valid_segment_fraction: 0.005
