# PRM: probabilistic roadmap with k nearest neighbours.
planner_configs:
  PRM:
    type: geometric::PRM
    max_nearest_neighbors: 10
    longest_valid_segment_fraction: 0.005
