# Issue 9: residual SAC over PD at the grid point that sac_pd_grid.yaml selected on the validation suite
# (learning rate 3e-4, gradient steps 1: the lowest best validation score of the grid, results/generalisation/
# README.md). Seeds 1-4 here; seed 0 is the grid's own run of this point (the same command and seed).
# Run: python -m training.sweep training/configs/sac_pd.yaml --allow-few-seeds --out runs/sweeps/sac_pd
name: sac_pd
base:
  algo: sac
  base: pd
  tasks: train
  n-envs: 16
  total-steps: 200000
  eval-freq: 50000
  checkpoint-freq: 1000000
  tracking-scale: 0.1
  no-tensorboard: true
  no-progress: true
  learning-rate: 0.0003
  gradient-steps: 1
seeds: [1, 2, 3, 4]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
