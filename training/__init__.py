"""Training residual RL policies on CPMMC-v0 with stable-baselines3 (needs the ``rl`` extra).

* ``python -m training.train_residual --help`` trains (SAC, TD3 or PPO);
* ``python -m training.evaluate --help`` evaluates PD, ILC and saved policies
  on the paper's trial and on several payloads;
* ``python -m training.stats --help`` aggregates runs over seeds: IQM with
  95 % stratified bootstrap CIs (rliable), learning curves, per-task scatter;
* ``python -m training.sweep --help`` runs seeds x configurations as Ray Tune
  trials (the ``scale`` extra), resumable, and writes that table;
* ``from training import load_controller``; ``load_controller(policy_dir, env)``
  returns the :class:`~cpmmc_gym.controllers.Controller` of a trained policy
  for ``env`` (a single env or a vector env).

``import cpmmc_gym`` never imports this package (nor torch).
"""

from .common import load_controller

__all__ = ["load_controller"]
