name: pareto
description: >
  Speed vs error (the paper's Pareto figure): 3 arms, 25 obstacles, scenes paper/pareto-0..2,
  30,000 training / 5,000 test samples, the paper's 27 DeepCollide settings (L, beta, sigma) and
  54 Fastron FK settings (max support points, max updates, gamma, beta). quick: paper/pareto-0,
  10,000 / 2,000 samples, 4 DeepCollide settings (L in {4, 12}, sigma in {1, 2}, beta 1) and
  4 Fastron FK settings (gamma in {5, 10}, beta in {1, 100}, 3,000 support points, 5,000 updates).
axis: pareto
data_seed: 0
repeats: 1
threads: 1
profiles:
  quick:
    scenes: ["paper/pareto-0"]
    train_sizes: [10000]
    test_size: 2000
    models:
      deepcollide: {L: [4, 12], beta: [1], sigma: [1, 2]}
      fastron: {gamma: [5, 10], beta: [1, 100], max_support_points: [3000], max_updates: [5000]}
  full:
    scenes: ["paper/pareto-*"]
    train_sizes: [30000]
    test_size: 5000
    models:
      deepcollide: {L: [4, 8, 12], beta: [1, 2, 5], sigma: [0.5, 1, 2]}
      fastron: {max_support_points: [3000, 10000, 30000], max_updates: [5000, 30000], gamma: [1, 5, 10], beta: [1, 500, 1000]}
