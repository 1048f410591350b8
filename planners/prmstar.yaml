# PRMstar: asymptotically optimal roadmap (k grows with the roadmap); no tunables.
planner_configs:
  PRMstar:
    type: geometric::PRMstar
    longest_valid_segment_fraction: 0.005
