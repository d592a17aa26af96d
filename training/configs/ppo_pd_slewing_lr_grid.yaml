# Issue 9: the learning rate of residual PPO over PD with the slewing-tracking term (weight 1.0, chosen by
# ppo_pd_slewing_grid.yaml). Why: at 1.6 M env steps the validation error of every PPO-over-PD run so far was
# still falling steeply at the end, with the learning rate constant at 3e-4; a larger rate may get further within
# the same 20 CPU-minute budget. Grid: 6e-4 and 1.2e-3 (2x and 4x), seed 0 each; the 3e-4 point is
# ppo_pd_slewing_grid.yaml's slewing_1 run (the same command otherwise).
# Selection rule, fixed before the runs, over the three points (3e-4, 6e-4, 1.2e-3), on the validation suite only:
# keep the points whose best/ checkpoint has a median (over tasks) lateral force ratio to PD of at most 1.1, and of
# those take the lowest best validation score (mean max load error + slack); if none qualifies, the lowest ratio.
# Why 1.1 and not 1 as before: the 3e-4 point's ratio moved between 1.02 and 1.13 over its last six validation
# checkpoints (its evaluations.csv), so a bound of exactly 1 would choose on that noise, not on tracking.
# If 6e-4 or 1.2e-3 is taken, ppo_pd_slewing_lr.yaml trains it over seeds 1-4. The test suite is never seen here.
# Run: python -m training.sweep training/configs/ppo_pd_slewing_lr_grid.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_slewing_lr_grid
name: ppo_pd_slewing_lr_grid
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
  reward-weights: {slewing: 1.0}
configurations:
  lr_6e-4: {learning-rate: 0.0006}
  lr_1.2e-3: {learning-rate: 0.0012}
seeds: [0]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
