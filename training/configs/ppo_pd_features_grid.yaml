# Issue 9: residual PPO over PD that also observes what computed torque adds to PD (--policy-features
# feedforward; cpmmc_gym/controllers/features.py, docs/model.md s. 12.6). Everything else as ppo_pd_budget_grid.yaml
# (1.6 M env steps, the same PPO settings), so the two grids differ only by the feature.
# Grid: the reward's lateral-force weight w_lateral, 0.1 (the env default) or 1.0, seed 0 each.
# Selection rule, fixed before the runs (the rule of ppo_pd_budget_grid.yaml): on the validation suite only, keep
# the points whose best/ checkpoint has a median (over tasks) lateral force ratio to PD of at most 1 (issue 9's
# lateral target), and of those take the lowest best validation score (mean max load error + slack); if none
# qualifies, the lowest ratio. The selected point is trained over seeds 1-4 by ppo_pd_features.yaml.
# The test suite is never seen here.
# Run: python -m training.sweep training/configs/ppo_pd_features_grid.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_features_grid
name: ppo_pd_features_grid
base:
  algo: ppo
  base: pd
  tasks: train
  policy-features: [feedforward]
  n-envs: 16
  total-steps: 1600000
  eval-freq: 100000
  checkpoint-freq: 1600000
  tracking-scale: 0.1
  log-std-init: -2.5
  no-tensorboard: true
  no-progress: true
configurations:
  lateral_0.1: {}
  lateral_1: {reward-weights: {lateral: 1.0}}
seeds: [0]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
