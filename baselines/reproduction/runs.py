"""Running one configuration: PD (one trial) and the ILC (several) at each payload, into summaries and logs.

The disturbance repeats and there is no noise, so every PD trial is the same and PD runs once per payload.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .configs import PAYLOADS, Configuration, payload_key

if TYPE_CHECKING:
    from collections.abc import Sequence

    from cpmmc_gym.runner import TrialResult

#: The key under which ``cpmmc_gym.metrics.trial_metrics`` counts the control steps with a slack cable.
#: Read only here; the summaries keep their own name for it (``SUMMARY_SLACK``).
TRIAL_METRICS_SLACK = "slack_steps"
#: The summaries' (and ``metrics.json``'s) name for the slack-step count.
SUMMARY_SLACK = "slack_events"
#: Summary name -> ``trial_metrics`` key of the per-trial metrics the report needs.
SUMMARY_METRICS = {
    **{k: k for k in ("max_load_error", "rms_load_error", "max_joint_error", "max_joint_velocity_error",
                      "max_lateral_force", "max_cable_tension", "min_cable_tension", "max_power", "energy_used")},
    SUMMARY_SLACK: TRIAL_METRICS_SLACK,
    "steps": "steps",
    # the elastic plant's rope metrics (cpmmc_gym.metrics.rope_metrics), per rope (3,) unless total/max
    **{k: k for k in ("slack_duration", "snap_events", "total_snap_events", "peak_dynamic_tension",
                      "max_peak_dynamic_tension", "quasi_static_tension", "dynamic_amplification",
                      "max_dynamic_amplification")},
}
#: The summary names of :data:`SUMMARY_METRICS` that only the elastic plant reports (its rope metrics).
ROPE_SUMMARY_METRICS = ("slack_duration", "snap_events", "total_snap_events", "peak_dynamic_tension",
                        "max_peak_dynamic_tension", "quasi_static_tension", "dynamic_amplification",
                        "max_dynamic_amplification")
#: The fields of ``CPMMCParams`` that set the elastic plant's rope and winch, recorded in its run summaries.
ROPE_PARAMS = ("rope_stiffness", "rope_damping", "winch_mass")


def slack_steps(result: TrialResult) -> int:
    """Control steps of one trial (a ``TrialResult``) with a slack cable."""
    return result.metrics[TRIAL_METRICS_SLACK]


def make_env(cfg: Configuration, payload_mass: float, duration: float):
    """The env of one run of ``cfg``: payload [kg], trial length [s]."""
    import gymnasium as gym

    return gym.make("CPMMC-v0", disable_env_checker=True, **cfg.env_kwargs(payload_mass, duration))


def progress_callback(bar):
    """``run_trials``' ``progress`` argument that ticks a tqdm ``bar`` once per trial (None: no bar)."""
    return (lambda result: bar.update(1)) if bar is not None else None


def _max_abs_torque(result: TrialResult) -> list[float]:
    # largest |applied control effort| per actuator [N m, N] (slewing torques of Figs. 29-31)
    tau = result.log["tau"]
    return np.abs(tau).max(axis=0).tolist() if len(tau) else [0.0] * len(result.metrics["max_power"])


def _slack_interval(result: TrialResult) -> list[float] | None:
    # when the slack steps happened: [first, last] step start time [s], or None
    k = np.flatnonzero(result.log["slack"])
    return [float(result.log["t"][k[0]]), float(result.log["t"][k[-1]])] if k.size else None


def _has_rope_metrics(results: Sequence[TrialResult]) -> bool:
    # the elastic plant reports its rope metrics in every trial, the rigid plant in none
    key = SUMMARY_METRICS[ROPE_SUMMARY_METRICS[0]]
    present = {key in r.metrics for r in results}
    if len(present) > 1:
        raise ValueError(f"rope metrics ({key!r}) in some trials of a run but not in others")
    return present == {True}


def trial_summary(results: Sequence[TrialResult]) -> dict:
    """Per-trial lists of the metrics the report needs (one entry per trial); the rope metrics on the elastic plant."""
    names = [n for n in SUMMARY_METRICS if n not in ROPE_SUMMARY_METRICS or _has_rope_metrics(results)]
    out = {name: [r.metrics[SUMMARY_METRICS[name]] for r in results] for name in names}
    out["max_abs_torque"] = [_max_abs_torque(r) for r in results]
    out["termination_reason"] = [r.termination_reason for r in results]
    out["slack_interval_s"] = [_slack_interval(r) for r in results]
    return out


def single_trial_summary(result: TrialResult) -> dict:
    """:func:`trial_summary` of one trial, with values instead of one-entry lists."""
    return {k: v[0] for k, v in trial_summary([result]).items()}


def _negative_tension_until(t: np.ndarray, tensions: np.ndarray) -> float:
    """Start time [s] of the last step at which some ideal tension is negative (0 if none)."""
    negative = np.flatnonzero((tensions < 0).any(axis=1))
    return float(t[negative[-1]]) if negative.size else 0.0


def ideal_reference(env) -> dict:
    """What perfect tracking would need: the inverse dynamics along q_d (no disturbance)."""
    u = env.unwrapped
    ref, model = u.joint_reference, u.model
    tau = model.inverse_dynamics(ref.q, ref.q_dot, ref.q_ddot)
    tension = -tau[:, 3:6]
    return {
        # diagonal of M at the start of the helix [kg m^2, kg]: the inertia each joint's gains act on
        "inertia_diag": np.diag(model.mass_matrix(ref.q[0])).tolist(),
        # inverse dynamics minus gravity at t = 0 [N m, N]: what gravity feedforward misses at the start
        "start_inertial_torque": (tau[0] - model.gravity_vector(ref.q[0])).tolist(),
        "min_cable_tension": tension.min(axis=0).tolist(),
        "max_cable_tension": tension.max(axis=0).tolist(),
        "negative_tension_steps": (tension < 0).sum(axis=0).tolist(),
        "negative_tension_until_s": _negative_tension_until(ref.t, tension),
        "max_power": np.abs(tau * ref.q_dot).max(axis=0).tolist(),
        "max_abs_torque": np.abs(tau).max(axis=0).tolist(),
        # desired joint speeds [rad/s, m/s] and the load's climb rate [m/s]
        "max_abs_qdot": np.abs(ref.q_dot).max(axis=0).tolist(),
        "max_load_climb_rate": float(np.abs(ref.P_dot[:, 2]).max()),
        # the helix's angular rate about its axis [rad/s]: |a_xy| / |v_xy| of a uniform circle
        "helix_angular_rate": float(np.median(np.linalg.norm(ref.P_ddot[:, :2], axis=1)
                                              / np.linalg.norm(ref.P_dot[:, :2], axis=1))),
        "gravity": float(model.params.gravity),
    }


def rope_settings(env) -> dict | None:
    """The elastic plant's rope and winch as the env used them, and its RK4 sub-steps; None on the rigid plant."""
    u = env.unwrapped
    params = u.model.params
    if not params.elastic:
        return None
    return {**{name: float(getattr(params, name)) for name in ROPE_PARAMS}, "n_substeps": int(u.setup.n_substeps)}


def _trial0_minus_pd(ilc_res: Sequence[TrialResult], pd_res: TrialResult) -> float:
    # ILC trial 0 must be PD (same T_{-1}, beta(0) = 1, no sign term): largest |tau difference| on the logs
    if not len(pd_res.log["tau"]):
        return 0.0
    return float(np.abs(ilc_res[0].log["tau"] - pd_res.log["tau"]).max())


def run_payload(cfg: Configuration, payload_mass: float, n_trials: int, seed: int, duration: float,
                bar=None) -> tuple[dict, dict]:
    """PD (one trial) and the ILC (``n_trials``) of ``cfg`` at one payload [kg].  Returns (summary, logs)."""
    from cpmmc_gym.runner import run_trial, run_trials

    env = make_env(cfg, payload_mass, duration)
    pd_res = run_trial(env, cfg.pd(env), seed=seed)
    if bar is not None:
        bar.update(1)
    ilc = cfg.ilc(env)
    ilc_res = run_trials(env, ilc, n_trials, seed=seed, progress=progress_callback(bar))
    summary = {
        "payload_mass": payload_mass,
        "pd": single_trial_summary(pd_res),
        "ilc": trial_summary(ilc_res),
        SUMMARY_SLACK: {"pd": slack_steps(pd_res), "ilc": [slack_steps(r) for r in ilc_res]},
        "ilc_trial0_minus_pd_max_abs_tau": _trial0_minus_pd(ilc_res, pd_res),
        "luffing_angle_deg": math.degrees(env.unwrapped.model.params.luffing_angle),
        "inverse_dynamics_reference": ideal_reference(env),
        "gains": {"kp": ilc.kp0.tolist(), "kd": ilc.kd0.tolist(), "robust_gain": ilc.robust_gain.tolist(),
                  "lam": ilc.lam.tolist()},
    }
    rope = rope_settings(env)
    if rope is not None:
        summary["rope"] = rope
    env.close()
    return summary, {"pd": pd_res.log, "ilc": [r.log for r in ilc_res]}


def run_configuration(cfg: Configuration, n_trials: int, seed: int, duration: float, bar=None,
                      payloads: Sequence[float] = PAYLOADS) -> tuple[dict, dict]:
    """:func:`run_payload` at every payload.  Returns ({payload key: summary}, {payload key: logs})."""
    summary, logs = {}, {}
    for mass in payloads:
        key = payload_key(mass)
        summary[key], logs[key] = run_payload(cfg, mass, n_trials, seed, duration, bar)
    return summary, logs
