# Issue 9: residual PPO over PD in load space (--scale load) at the point that ppo_pd_load_grid.yaml's selection
# rule took on the validation suite: both points met the lateral constraint (median lateral force ratio to PD on
# validation, seed 0, at best/: w_lateral 0.1 and 1.0 both below 1; results/generalisation/README.md has the
# numbers and the command), and w_lateral 1.0 has the lower best validation score (0.0552 against 0.0710).
# Budget: 1.6 M env steps, as the grid. Seeds 1-4; seed 0 is the grid's run of the same command, linked in.
# The test suite is never seen in training or selection.
# Run: python -m training.sweep training/configs/ppo_pd_load.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_load
#      ln -s "$PWD/runs/sweeps/ppo_pd_load_grid/runs/lateral_1/s0" runs/sweeps/ppo_pd_load/runs/default/s0
name: ppo_pd_load
base:
  algo: ppo
  base: pd
  tasks: train
  scale: load
  n-envs: 16
  total-steps: 1600000
  eval-freq: 100000
  checkpoint-freq: 1600000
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
