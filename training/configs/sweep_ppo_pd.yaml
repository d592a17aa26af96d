# Residual PPO over PD, 5 seeds x 2 payload settings (python -m training.sweep training/configs/sweep_ppo_pd.yaml).
# Every key is a train_residual option without "--"; see python -m training.sweep --help.
name: ppo_pd
base:
  algo: ppo
  base: pd
  total-steps: 200000
  n-envs: 8
  eval-freq: 20000
  eval-masses: [3000, 10000]
  no-tensorboard: true
configurations:
  fixed_3t: {mass: 3000}
  range_3_10t: {mass-range: [3000, 10000]}
seeds: 5
stats:
  metric: max_load_error
  checkpoint: final
