"""Training residual RL policies on CPMMC-v0 with stable-baselines3 (needs the ``rl`` extra).

* ``python -m training.train_residual --help`` trains (SAC, TD3 or PPO);
* ``python -m training.evaluate --help`` evaluates PD, ILC and saved policies
  on the paper's trial and on several payloads.

``import cpmmc_gym`` never imports this package (nor torch).
"""
