# Issue 9: residual PPO over PD whose action is a load acceleration (--scale load: a unit action is 0.5 g along
# each axis, turned into joint forces B = M(q_d) J_IK(P_d) that move the cranes along the inverse kinematics;
# cpmmc_gym/controllers/residual.load_residual_map, docs/model.md s. 12.6). Why: every joint-space residual so far
# raised PD's peak lateral boom force (1.3-1.5x on the median test task), and no reward weight fixed it. The
# cranes have three degrees of freedom more than the load, and a joint-space residual tracks the load with the
# booms off the cables' planes. An action in load space cannot do that: it has only the load's 3 degrees of
# freedom, and the booms follow the load.
# Budget: 1.6 M env steps, the budget of ppo_pd_budget_grid.yaml (653-872 s of CPU per run on this machine),
# inside the 20 CPU-min budget. The other hyperparameters are those of the joint-space runs, not tuned.
# Grid: the reward's lateral weight w_lateral, 0.1 (the env default) or 1.0, seed 0 each.
# Selection rule, fixed before the runs (that of ppo_pd_budget_grid.yaml): on the validation suite only, keep
# the points whose best/ checkpoint has a median (over tasks) lateral force ratio to PD of at most 1, and of
# those take the lowest best validation score; if none qualifies, the lowest ratio. The selected point is trained
# over seeds 1-4 by ppo_pd_load.yaml. The test suite is never seen here.
# Run: python -m training.sweep training/configs/ppo_pd_load_grid.yaml --allow-few-seeds --out runs/sweeps/ppo_pd_load_grid
name: ppo_pd_load_grid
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
configurations:
  lateral_0.1: {}
  lateral_1: {reward-weights: {lateral: 1.0}}
seeds: [0]
stats:
  metric: max_load_error
  task_key: task_index
  checkpoint: best
  allow_few_seeds: true
