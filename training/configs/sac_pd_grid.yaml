# Issue 9: residual SAC over PD, tuned by a documented grid on the validation suite.
# Grid: learning rate x gradient steps per env step (SB3 SAC's two most sensitive settings on this task;
# batch 256, buffer 300k, tau 0.005, gamma 0.99 fixed: SB3's defaults), one seed per point, 200k env steps
# each (about the 20 CPU-min budget at gradient-steps 2). The point with the lowest best validation score
# (training.train_residual's `best_score`: mean max load error + slack over the validation suite) is then
# trained over 5 seeds by sac_pd.yaml. The test suite is never seen here.
# Run: python -m training.sweep training/configs/sac_pd_grid.yaml --allow-few-seeds --out runs/sweeps/sac_pd_grid
name: sac_pd_grid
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
grid:
  learning-rate: [0.0003, 0.001]
  gradient-steps: [1, 2]
seeds: [0]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
