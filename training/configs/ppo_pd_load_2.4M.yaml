# Issue 9: ppo_pd_load.yaml (residual PPO over PD in load space, w_lateral 1.0 as selected by ppo_pd_load_grid.yaml)
# at 2.4 M env steps instead of 1.6 M, seeds 0-4. Why: at 1.6 M steps every seed's validation score was still
# falling by 5-12 % per 100k steps. Steps fixed from timing, not tuned on validation: the 1.6 M-step runs of this
# configuration took 340 s of CPU each (train_cpu_time_s, 2026-12-18), and the slowest runs of this size on this
# machine (the no-feature joint-space ablation at 2.4 M steps, 2026-12-17) took 1180-1191 s, inside the 20 CPU-min
# budget. The learning rate is constant, so each run's first 1.6 M steps are the 1.6 M-step run of its seed.
# The test suite is never seen in training or selection.
# Run: python -m training.sweep training/configs/ppo_pd_load_2.4M.yaml --out runs/sweeps/ppo_pd_load_2.4M
name: ppo_pd_load_2.4M
base:
  algo: ppo
  base: pd
  tasks: train
  scale: load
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
