# Issue 9: residual PPO over computed torque and over PD on the training distribution of tasks, 5 seeds each;
# best/ selected on the validation suite; the test suite is evaluated afterwards by
#   python -m baselines.generalisation --suite test --policies ...
# Run: python -m training.sweep training/configs/generalisation.yaml --out runs/sweeps/generalisation
# Every key is a train_residual option without "--" (python -m training.sweep --help).
name: generalisation
base:
  algo: ppo
  tasks: train
  n-envs: 16
  total-steps: 1000000       # fixed, not a time limit: a run is reproducible bit for bit from its seed
  eval-freq: 100000
  checkpoint-freq: 1000000
  tracking-scale: 0.1
  log-std-init: -2.5
  no-tensorboard: true
  no-progress: true
configurations:
  ppo_ct: {base: ct}
  ppo_pd: {base: pd}
seeds: 5
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
