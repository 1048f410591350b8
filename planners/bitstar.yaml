# BITstar: batch informed trees (path length); keeps improving until the time runs out.
planner_configs:
  BITstar:
    type: geometric::BITstar
    rewire_factor: 1.1
    samples_per_batch: 100
    use_k_nearest: 1
    use_graph_pruning: 1
    prune_threshold_as_fractional_cost_change: 0.1
    use_just_in_time_sampling: 0
    drop_unconnected_samples_on_prune: 0
    stop_on_each_solution_improvement: 0
    find_approximate_solutions: 0
    longest_valid_segment_fraction: 0.005
