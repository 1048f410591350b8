# RRTConnect (the default preset): bidirectional RRT, no path optimisation.
planner_configs:
  RRTConnect:
    type: geometric::RRTConnect
    range: 0.0                             # max tree extension (rad); 0: OMPL picks 0.2 x max extent
    longest_valid_segment_fraction: 0.005  # motion-check resolution, fraction of the max extent
