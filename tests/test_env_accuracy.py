"""Accuracy of the env's default integration (dt = 0.01 s, its default RK4 sub-steps).

The same closed loop (plant-scaled PD with gravity feedforward, zero-order
hold at the control step) is run over the full 4 s trial with the default
sub-steps and with 16x finer ones; the load paths must agree to 1 mm.
Cable slack is logged, not terminal, so that the whole trial is compared.
"""

from __future__ import annotations

import numpy as np

from cpmmc_gym.envs import CPMMCEnv


def closed_loop_trial(**kwargs):
    env = CPMMCEnv(terminate_on_slack=False, **kwargs)
    inertia = np.diag(env.model.mass_matrix(env.joint_reference.q[0]))
    kp, kd = 4.0 * inertia, 4.0 * inertia  # omega = 2 rad/s, critically damped
    G = env.model.gravity_vector(env.joint_reference.q)
    lay = env.observation_structure
    obs, info = env.reset(seed=0)
    while True:
        tau = G[info["k"]] + kp * obs[lay["joint_error"]] + kd * obs[lay["joint_velocity_error"]]
        obs, _, terminated, truncated, info = env.step(tau)
        if terminated or truncated:
            break
    assert truncated and not terminated and info["k"] == env.n_steps
    return info["trial_log"], info["trial_metrics"]


def test_default_substeps_are_within_1mm_of_16x_finer_integration():
    coarse, metrics = closed_loop_trial()
    default = CPMMCEnv().setup.n_substeps
    fine, _ = closed_loop_trial(n_substeps=16 * default)
    assert coarse["load_position"].shape == (401, 3)
    diff = np.linalg.norm(coarse["load_position"] - fine["load_position"], axis=1).max()
    print(f"max |P(default sub-steps) - P(16x finer)| over the trial: {diff:.3e} m")
    assert diff < 1e-3  # the bound
    assert diff < 1e-7  # what RK4 at 10 ms actually achieves here (~1e-9 m): catches a regression long before 1 mm
    # the comparison is not trivial: the loop really moves and errs
    assert metrics["max_load_error"] > 0.05
    assert np.ptp(coarse["load_position"][:, 2]) > 7.0  # the load climbs 8 m


def test_finer_control_step_changes_the_loop_by_a_zoh_sized_amount():
    """For information: a 16x finer *control* step (dt = 0.000625 s) changes the
    closed loop itself (the hold is shorter).  The difference must stay of the
    hold's size: the ZOH delays the control by dt/2 = 5 ms on average, and the
    load moves at about 2.4 m/s, so the paths differ by well under 1 cm."""
    coarse, _ = closed_loop_trial()
    fine, _ = closed_loop_trial(dt=0.000625)
    diff = np.linalg.norm(coarse["load_position"] - fine["load_position"][::16], axis=1).max()
    print(f"max |P(dt = 0.01) - P(dt = 0.000625)|: {diff:.3e} m")
    assert 0.0 < diff < 1e-2
