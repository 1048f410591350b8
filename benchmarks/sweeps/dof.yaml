name: dof
description: >
  Impact of DoF (paper section "Impact of DoF"): 1-6 Kuka iiwa arms (7-42 DoF), 25 obstacles,
  default base distances. DeepCollide at the paper's recommended setting (L=12, beta=1, sigma=1) against
  Fastron FK, and the recommended setting deepcollide-plus on the 300,000 samples it is meant for (its
  target: the majority class + 3 points at every DoF; ~20-30 min of the quick profile on 2 cores).
  quick: seed-0 scenes only, 10,000 training / 5,000 test samples, DeepCollide's recommended setting, Fastron FK gamma in {1, 5, 10} with beta 100, 3,000 support points and
  5,000 updates (the authors' setting and two kernel widths). full: the paper's 3 seeds per DoF,
  30,000 / 5,000 samples, the paper's 27 DeepCollide and 54 Fastron FK settings.
axis: dof
data_seed: 0
repeats: 1
threads: 1
profiles:
  quick:
    scenes: ["paper/dof-*arms-0"]
    train_sizes: [10000, 300000]
    test_size: 5000
    models:
      deepcollide: {grid: {L: [12], beta: [1], sigma: [1]}, train_sizes: [10000]}
      fastron: {grid: {gamma: [1, 5, 10], beta: [100], max_support_points: [3000], max_updates: [5000]}, train_sizes: [10000]}
      deepcollide-plus: {grid: {}, train_sizes: [300000]}
  full:
    scenes: ["paper/dof-*arms-*"]
    train_sizes: [30000, 300000]
    test_size: 5000
    models:
      deepcollide: {grid: {L: [4, 8, 12], beta: [1, 2, 5], sigma: [0.5, 1, 2]}, train_sizes: [30000]}
      fastron: {grid: {max_support_points: [3000, 10000, 30000], max_updates: [5000, 30000], gamma: [1, 5, 10], beta: [1, 500, 1000]}, train_sizes: [30000]}
      deepcollide-plus: {grid: {}, train_sizes: [300000]}
