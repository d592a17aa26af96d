# Issue 9, exploration on the validation suite only (no test evaluation, no selection): how far does the
# reward's lateral-force weight move residual PPO over PD's lateral force? ppo_pd_budget_grid.yaml found
# w_lateral 1.0 lowered the median lateral ratio to PD by 6 % only (1.39 -> 1.31) at 1.7x the error. This scan
# adds w_lateral 2 and 4 at the same budget and seed, to inform the next design (a constraint rather than a
# weight). Above ~5 the mean lateral term outweighs the best tracking reward at PD's lateral forces, so a
# policy could gain by ending trials early.
# Run: python -m training.sweep training/configs/ppo_pd_lateral_scan.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_lateral_scan
name: ppo_pd_lateral_scan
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
  lateral_2: {reward-weights: {lateral: 2.0}}
  lateral_4: {reward-weights: {lateral: 4.0}}
seeds: [0]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
