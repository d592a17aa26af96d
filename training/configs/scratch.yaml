# Issue 9: a policy from scratch (no base controller, `--base none`: tau = scale * action), PPO with the
# residual runs' settings, 5 seeds, best/ selected on the validation suite.
# 150k env steps per seed: episodes of an untrained policy end within a few steps, so each env step pays for a
# task draw and a reset, and 150k steps already fill about the 20 CPU-min budget per seed.
# Run: python -m training.sweep training/configs/scratch.yaml --out runs/sweeps/scratch
name: scratch
base:
  algo: ppo
  base: none
  tasks: train
  n-envs: 16
  total-steps: 150000
  eval-freq: 50000
  checkpoint-freq: 1000000
  tracking-scale: 0.1
  log-std-init: -2.5
  no-tensorboard: true
  no-progress: true
seeds: 5
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
