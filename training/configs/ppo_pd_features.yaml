# Issue 9: residual PPO over PD observing the feedforward feature (--policy-features feedforward), at the point
# that ppo_pd_features_grid.yaml's selection rule took on the validation suite: w_lateral = 1.0. No point met the
# lateral constraint (median lateral force ratio to PD on validation, seed 0: 1.534 at w_lateral 0.1, 1.407 at
# 1.0), so the rule's fallback, the lowest ratio, applied (results/generalisation/README.md has the numbers and
# the command that gives them).
# Steps: the grid's runs took 653-659 s of CPU time for 1.6 M env steps (train_cpu_time_s of their summary.json,
# this machine, 2026-12-17), and their validation score was still falling by 10 % per 100k steps at the end.
# 2.4 M steps is ~16.5 CPU-min at that rate: inside the 20 CPU-min budget with ~18 % margin for the machine's
# drift. Fixed from that timing, not tuned on validation. The learning rate is constant, so each run's first
# 1.6 M steps are the 1.6 M-step run of the same seed.
# Seeds 0-4. The test suite is never seen in training or selection.
# Run: python -m training.sweep training/configs/ppo_pd_features.yaml --out runs/sweeps/ppo_pd_features
name: ppo_pd_features
base:
  algo: ppo
  base: pd
  tasks: train
  policy-features: [feedforward]
  n-envs: 16
  total-steps: 2400000
  eval-freq: 100000
  checkpoint-freq: 2400000
  tracking-scale: 0.1
  log-std-init: -2.5
  no-tensorboard: true
  no-progress: true
  reward-weights: {lateral: 1.0}
seeds: [0, 1, 2, 3, 4]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
