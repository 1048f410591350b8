name: sample_size
description: >
  Impact of training-set size (paper section "Impact of training dataset size"): 1e2 to 1e5
  uniform training samples, 5,000 test samples, 3 arms and 25 obstacles. Fastron FK uses
  max support points = max updates = 50,000 as in the paper. quick: paper/pareto-0 only, sizes
  1e2, 1e3, 1e4, 1e5 for DeepCollide (recommended setting, 2 torch threads per task, one task at a
  time so timings are not shared) and 1e2-3e4 for Fastron FK (gamma 10, beta 100, 3,000 support
  points, 5,000 updates: the 50k setting's lazily stored Gram columns need about 40 GB at 1e5).
  full: the pareto scenes 0-2, sizes 1e2, 1e3, 1e4, 1e5, the paper's Fastron setting.
axis: train_size
data_seed: 0
repeats: 1
profiles:
  quick:
    scenes: ["paper/pareto-0"]
    train_sizes: [100, 1000, 10000, 100000]
    test_size: 5000
    threads: 2
    workers: 1
    models:
      deepcollide: {L: [12], beta: [1], sigma: [1]}
      fastron:
        grid: {gamma: [10], beta: [100], max_support_points: [3000], max_updates: [5000]}
        train_sizes: [100, 1000, 10000]
  full:
    scenes: ["paper/pareto-*"]
    train_sizes: [100, 1000, 10000, 100000]
    test_size: 5000
    threads: 2
    workers: 1
    models:
      deepcollide: {L: [12], beta: [1], sigma: [1]}
      fastron: {gamma: [10], beta: [100], max_support_points: [50000], max_updates: [50000]}
