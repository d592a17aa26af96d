# Issue 9: residual PPO over PD with the slewing-tracking reward term, at the grid point that
# ppo_pd_slewing_grid.yaml's selection rule took on the validation suite: slewing weight 1.0. No point met the
# lateral constraint (median lateral force ratio to PD on validation: 1.019 at weight 1.0, 1.318 at 3.0), so the
# rule's fallback, the lowest ratio, applied (results/generalisation/README.md has the numbers and the command).
# Seeds 1-4 here; seed 0 is the grid's own run of this point (the same command and seed).
# Run: python -m training.sweep training/configs/ppo_pd_slewing.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_slewing
name: ppo_pd_slewing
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
seeds: [1, 2, 3, 4]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
