# Issue 9: the runs of ppo_pd_features.yaml without the feedforward feature (no --policy-features), seeds 0-4,
# to tell the feature's effect from the budget's (validation first, seeds 0-2; then all five on the test suite).
# Seed 0 ran outside the sweep with the same arguments (training_runs.csv, row ppo_pd_2.4M_nofeature_ablation);
# in the session that added seeds 3-4, they ran outside the sweep too, with the commands its --dry-run prints.
# Run: python -m training.sweep training/configs/ppo_pd_2.4M_ablation.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_2.4M_ablation
name: ppo_pd_2.4M_ablation
base:
  algo: ppo
  base: pd
  tasks: train
  n-envs: 16
  total-steps: 2400000
  eval-freq: 100000
  checkpoint-freq: 2400000
  tracking-scale: 0.1
  log-std-init: -2.5
  no-tensorboard: true
  no-progress: true
  reward-weights: {lateral: 1.0}
seeds: [1, 2, 3, 4]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
