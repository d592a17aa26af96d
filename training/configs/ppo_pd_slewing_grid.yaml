# Issue 9: residual PPO over PD with the reward's slewing-tracking term (reward_weights "slewing", the env's
# slewing_tracking_scale 0.01 rad; docs/model.md s. 7). Why: on the validation suite the load-only reward's policies cut
# PD's load error far more than its slewing error, at 1.3-1.4x PD's peak lateral force (the cranes have 3 more
# degrees of freedom than the load; results/generalisation/README.md). Same budget and settings as
# ppo_pd_budget_grid.yaml (1.6 M env steps, lateral weight at the env default 0.1). Grid: the slewing weight,
# 1.0 or 3.0 (where its slope per metre of boom-tip motion is about half / 1.5x the tracking term's), seed 0 each.
# Selection rule, fixed before the runs (the same as ppo_pd_budget_grid.yaml's): on the validation suite only,
# keep the points whose best/ checkpoint has a median (over tasks) lateral force ratio to PD of at most 1, and of
# those take the lowest best validation score (mean max load error + slack); if none qualifies, the lowest ratio.
# The selected point is trained over seeds 1-4 by ppo_pd_slewing.yaml. The test suite is never seen here.
# Run: python -m training.sweep training/configs/ppo_pd_slewing_grid.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_slewing_grid
name: ppo_pd_slewing_grid
base:
  algo: ppo
  base: pd
  tasks: train
  n-envs: 16
  total-steps: 1600000
  eval-freq: 100000
  checkpoint-freq: 1600000
  tracking-scale: 0.1
  log-std-init: -2.5
  no-tensorboard: true
  no-progress: true
configurations:
  slewing_1: {reward-weights: {slewing: 1.0}}
  slewing_3: {reward-weights: {slewing: 3.0}}
seeds: [0]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
