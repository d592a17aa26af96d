"""Summary metrics of one trial, the quantities the paper's figures plot (docs/model.md s. 6, 8)."""

from __future__ import annotations

import numpy as np

__all__ = ["trial_metrics", "headline"]


def trial_metrics(log: dict, dt: float) -> dict:
    """Summarise a trial log (as produced by :class:`cpmmc_gym.envs.CPMMCEnv`).

    Parameters
    ----------
    log : dict of arrays
        ``q``, ``qdot``, ``q_desired``, ``qdot_desired`` (K+1, dof);
        ``load_position``, ``load_reference`` (K+1, 3); ``tau`` (K, dof);
        ``cable_tensions``, ``lateral_forces`` (K, 3); ``actuator_powers``
        (K, dof); ``slack`` (K,) bool.
    dt : float
        Control step [s].

    Returns
    -------
    dict
        ``max_joint_error`` (dof,) [rad, m]; ``max_joint_velocity_error``
        (dof,); ``max_load_error`` and ``rms_load_error`` [m];
        ``max_lateral_force`` (3,) [N] (absolute); ``max_cable_tension`` and
        ``min_cable_tension`` (3,) [N]; ``max_power`` (dof,) [W] (absolute);
        ``energy_used`` [J], the integral of sum_j |tau_j qdot_j|;
        ``slack_steps``, the number of control steps with a slack cable (a count of steps, not of events);
        ``steps``.  Lists, so the dict is JSON-ready.
    """
    e = np.abs(log["q_desired"] - log["q"])
    ed = np.abs(log["qdot_desired"] - log["qdot"])
    load_err = np.linalg.norm(log["load_reference"] - log["load_position"], axis=1)
    power = np.abs(log["actuator_powers"])
    steps = int(log["tau"].shape[0])
    has_steps = steps > 0
    return {
        "steps": steps,
        "max_joint_error": e.max(axis=0).tolist(),
        "max_joint_velocity_error": ed.max(axis=0).tolist(),
        "max_load_error": float(np.nanmax(load_err)),
        "rms_load_error": float(np.sqrt(np.nanmean(load_err**2))),
        "max_lateral_force": (np.abs(log["lateral_forces"]).max(axis=0) if has_steps else np.zeros(3)).tolist(),
        "max_cable_tension": (log["cable_tensions"].max(axis=0) if has_steps else np.zeros(3)).tolist(),
        "min_cable_tension": (log["cable_tensions"].min(axis=0) if has_steps else np.zeros(3)).tolist(),
        "max_power": (power.max(axis=0) if has_steps else np.zeros(e.shape[1])).tolist(),
        "energy_used": float(power.sum() * dt),
        "slack_steps": int(np.count_nonzero(log["slack"])),
    }


def headline(metrics: dict) -> dict:
    """The headline numbers of a trial's :func:`trial_metrics` (scalars, for tables).

    ``max_load_error``, ``rms_load_error`` [m]; ``max_slewing_error`` [rad],
    ``max_cable_error`` [m] (and ``max_cylinder_error`` [m] with luffing
    cylinders): the max joint errors by group; ``max_lateral_force`` [N] and
    ``max_cable_tension`` [N] over the three cranes; ``peak_power`` [W] over
    the actuators; ``energy`` [J]; ``slack_steps``.
    """
    e = np.asarray(metrics["max_joint_error"], dtype=float)
    out = {
        "max_load_error": metrics["max_load_error"],
        "rms_load_error": metrics["rms_load_error"],
        "max_slewing_error": float(e[:3].max()),
        "max_cable_error": float(e[3:6].max()),
    }
    if e.size > 6:
        out["max_cylinder_error"] = float(e[6:].max())
    out.update({
        "max_lateral_force": float(np.max(metrics["max_lateral_force"])),
        "max_cable_tension": float(np.max(metrics["max_cable_tension"])),
        "peak_power": float(np.max(metrics["max_power"])),
        "energy": metrics["energy_used"],
        "slack_steps": metrics["slack_steps"],
    })
    return out
