# Issue 9, exploration on the validation suite only (no test evaluation): the runs of ppo_pd_features.yaml
# without the feedforward feature (no --policy-features), to tell the feature's effect from the budget's.
# Seed 0 ran outside the sweep with the same arguments (training_runs.csv, row ppo_pd_2.4M_nofeature_ablation).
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
seeds: [1, 2]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
