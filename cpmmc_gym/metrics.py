"""Summary metrics of one trial, the quantities the paper's figures plot (docs/model.md s. 6, 8)."""

from __future__ import annotations

import numpy as np

__all__ = ["trial_metrics", "rope_metrics", "headline"]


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

        With the elastic plant's log keys (``rope_stretch``, ``rope_snaps``,
        ``rope_peak_tension``, ``quasi_static_tensions``, :func:`cpmmc_gym.envs.trial.build_trial_log`)
        also, per rope (3,): ``slack_duration`` [s], the time its rope is slack
        (stretch <= 0 at the end of a control step, times dt);
        ``snap_events`` (int), slack -> taut transitions on the sub-step grid;
        ``peak_dynamic_tension`` [N], the largest tension over every sub-step;
        ``quasi_static_tension`` [N], the largest tension the rigid plant needs
        to carry the load along the reference; ``dynamic_amplification``, the
        ratio of the two (the dynamic amplification factor, DAF: 1 for a rope
        that never exceeds what the planned motion needs on rigid cables); and
        the scalars ``total_snap_events``, ``max_peak_dynamic_tension`` [N] and
        ``max_dynamic_amplification``.
    """
    e = np.abs(log["q_desired"] - log["q"])
    ed = np.abs(log["qdot_desired"] - log["qdot"])
    load_err = np.linalg.norm(log["load_reference"] - log["load_position"], axis=1)
    power = np.abs(log["actuator_powers"])
    steps = int(log["tau"].shape[0])
    has_steps = steps > 0
    out = {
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
    if "rope_snaps" in log:
        out.update(rope_metrics(log, dt))
    return out


def rope_metrics(log: dict, dt: float) -> dict:
    """The elastic plant's per-trial rope metrics (see :func:`trial_metrics`)."""
    stretch = np.asarray(log["rope_stretch"], dtype=float)
    snaps = np.asarray(log["rope_snaps"]).astype(np.int64)
    peak = np.asarray(log["rope_peak_tension"], dtype=float)
    qs = np.asarray(log["quasi_static_tensions"], dtype=float)
    has_steps = stretch.shape[0] > 0
    peak_max = peak.max(axis=0) if has_steps else np.zeros(3)
    qs_max = qs.max(axis=0) if has_steps else np.zeros(3)
    with np.errstate(divide="ignore", invalid="ignore"):
        daf = np.where(qs_max > 0.0, peak_max / np.where(qs_max > 0.0, qs_max, 1.0), np.nan)
    snap_events = snaps.sum(axis=0)
    return {
        "slack_duration": (np.count_nonzero(stretch <= 0.0, axis=0) * dt).tolist(),
        "snap_events": snap_events.tolist(),
        "total_snap_events": int(snap_events.sum()),
        "peak_dynamic_tension": peak_max.tolist(),
        "max_peak_dynamic_tension": float(peak_max.max()),
        "quasi_static_tension": qs_max.tolist(),
        "dynamic_amplification": daf.tolist(),
        "max_dynamic_amplification": float(np.nanmax(daf)) if np.isfinite(daf).any() else float("nan"),
    }


def headline(metrics: dict) -> dict:
    """The headline numbers of a trial's :func:`trial_metrics` (scalars, for tables).

    ``max_load_error``, ``rms_load_error`` [m]; ``max_slewing_error`` [rad],
    ``max_cable_error`` [m] (and ``max_cylinder_error`` [m] with luffing
    cylinders): the max joint errors by group; ``max_lateral_force`` [N] and
    ``max_cable_tension`` [N] over the three cranes; ``peak_power`` [W] over
    the actuators; ``energy`` [J]; ``slack_steps``; on the elastic plant
    also ``slack_duration`` [s] (the longest of the three ropes'),
    ``snap_events`` (total), ``peak_dynamic_tension`` [N] and
    ``dynamic_amplification`` (the largest of the three).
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
    if "snap_events" in metrics:  # the elastic plant
        out.update({
            "slack_duration": float(np.max(metrics["slack_duration"])),
            "snap_events": metrics["total_snap_events"],
            "peak_dynamic_tension": metrics["max_peak_dynamic_tension"],
            "dynamic_amplification": metrics["max_dynamic_amplification"],
        })
    return out
