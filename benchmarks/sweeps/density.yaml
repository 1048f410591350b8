name: density
description: >
  Impact of collision density (paper section "Impact of collision density"): 3 arms (21 DoF),
  10-60 obstacles, bases close together (0.5-2.0 m) and far apart (2.0-5.0 m). quick: seed-0
  scenes, 10,000 / 2,000 samples, DeepCollide's recommended setting and Fastron FK's authors'
  setting (gamma 10, beta 100, 3,000 support points, 5,000 updates), and the recommended setting
  deepcollide-plus on 30,000 samples (full: on the 300,000 it is meant for). full: 3 seeds, 30,000 / 5,000
  samples, the paper's 27 and 54 settings.
axis: obstacles
data_seed: 0
repeats: 1
threads: 1
profiles:
  quick:
    scenes: ["paper/density-*-*obs-0"]
    train_sizes: [10000, 30000]
    test_size: 2000
    models:
      deepcollide: {grid: {L: [12], beta: [1], sigma: [1]}, train_sizes: [10000]}
      fastron: {grid: {gamma: [10], beta: [100], max_support_points: [3000], max_updates: [5000]}, train_sizes: [10000]}
      deepcollide-plus: {grid: {}, train_sizes: [30000]}
  full:
    scenes: ["paper/density-*"]
    train_sizes: [30000, 300000]
    test_size: 5000
    models:
      deepcollide: {grid: {L: [4, 8, 12], beta: [1, 2, 5], sigma: [0.5, 1, 2]}, train_sizes: [30000]}
      fastron: {grid: {max_support_points: [3000, 10000, 30000], max_updates: [5000, 30000], gamma: [1, 5, 10], beta: [1, 500, 1000]}, train_sizes: [30000]}
      deepcollide-plus: {grid: {}, train_sizes: [300000]}
