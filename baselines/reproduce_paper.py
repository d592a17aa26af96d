"""Reproduce the case study of Qian, Zi & Ding (2015): robust ILC vs PD on the CPMMC (MODEL.md s. 7-8).

Usage::

    python -m baselines.reproduce_paper [--seed 0] [--trials 8] [--out results/paper] [--quick]

Two configurations, each at 3, 7 and 10 t: the PD baseline (one trial; the
disturbance repeats, so every PD trial is the same) and the robust ILC for
``--trials`` trials.

* ``paper``: the paper as printed -- eq. 99 gains, gravity feedforward as
  T_{-1}, the env's default geometry (``CPMMCParams``), and our readings of
  what the paper leaves open (beta(j) = 1 + 0.2 j, E =
  :func:`~cpmmc_gym.controllers.default_robust_gain`, Lambda = 1).
* ``plant``: a configuration in which the comparison means something for
  this plant -- gains scaled to the light-duty (3 t) plant at omega = 2 rad/s
  and kept for 7 and 10 t, the rest (geometry included) as ``paper``.  Why:
  see :data:`CONFIGURATIONS` and the report.

Then (not in ``--quick``): a sensitivity table of ``plant`` over theta,
omega and E; a slack study (:data:`SLACK_STUDY`: can any choice the paper
leaves open keep every cable taut and still show the paper's claims?); and a
long run (:data:`LONG_RUN`, 3 t, :data:`LONG_RUN_TRIALS` trials).

Cables may go slack: every run uses ``terminate_on_slack=False`` and a large
``max_load_error`` so that trials complete (the rigid-cable model then lets a
cable push), and the slack steps are counted.

Writes to ``--out``: ``metrics.json``, ``report.md`` (every figure the paper
reports beside ours) and the PNG figures.  ``--quick`` is a tiny smoke run
(0.2 s trials, one ILC trial, no sensitivity, slack or long-run study) for the
test suite.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

#: Payloads of the sweep (Fig. 34) [kg]; 3 t is light duty, 10 t heavy duty.
PAYLOADS = (3000.0, 7000.0, 10000.0)
#: Light- and heavy-duty payloads [kg] (Figs. 26-31).
LIGHT, HEAVY = 3000.0, 10000.0
#: The paper's "fifth iteration": our trial j = 5, i.e. after five learning
#: updates (trial 0 has no memory and equals PD).  The paper counts the run
#: without learning as its first iteration in Fig. 25's caption ("sixth").
COMPARE_TRIAL = 5
#: Env settings shared by every run: trials always complete (MODEL.md s. 7).
ENV_KWARGS = {"terminate_on_slack": False, "max_load_error": 1000.0}


@dataclass(frozen=True)
class Configuration:
    """One controller set-up, used by both PD and ILC (they differ only by learning).

    ``gains``: ``"paper"`` (eq. 99) or ``"plant"`` (``plant_scaled_gains`` at
    ``omega`` [rad/s] and damping ratio ``zeta`` for the payload
    ``gain_payload_mass`` [kg], then kept fixed for every load).
    ``luffing_angle_deg``: None = the env's default (``CPMMCParams``).
    ``robust_gain``: None = ``default_robust_gain``.  ``feedforward``: T_{-1}
    and PD's bias, one of ``FEEDFORWARD_KINDS`` or ``"gravity_exact_start"``
    (a diagnostic, not a reading of the paper: gravity, but the exact inverse
    dynamics at step 0, the one step the law can never learn).
    """

    name: str
    title: str
    gains: str
    omega: float = 2.0
    zeta: float = 1.0
    gain_payload_mass: float | None = LIGHT
    luffing_angle_deg: float | None = None
    feedforward: str = "gravity"
    beta_slope: float = 0.2
    robust_gain: tuple | None = None
    lam: float = 1.0
    why: str = ""

    def env_kwargs(self, payload_mass: float, duration: float) -> dict:
        kw = dict(ENV_KWARGS, payload_mass=float(payload_mass), duration=duration)
        if self.luffing_angle_deg is not None:
            from cpmmc_gym import CPMMCParams

            kw["params"] = CPMMCParams(luffing_angle=math.radians(self.luffing_angle_deg))
        return kw

    def _ff(self) -> str:
        return "gravity" if self.feedforward == EXACT_START else self.feedforward

    def _patch(self, ctrl, env):
        if self.feedforward == EXACT_START:
            ctrl.feedforward = _ExactStart(env.unwrapped.model, ctrl.feedforward)
        return ctrl

    def pd(self, env):
        from cpmmc_gym.controllers import PDController

        return self._patch(PDController.from_env(
            env, gains=self.gains, feedforward=self._ff(), omega=self.omega, zeta=self.zeta,
            gain_payload_mass=self.gain_payload_mass,
        ), env)

    def ilc(self, env):
        from cpmmc_gym.controllers import RobustILC

        return self._patch(RobustILC.from_env(
            env, gains=self.gains, omega=self.omega, zeta=self.zeta, gain_payload_mass=self.gain_payload_mass,
            feedforward=self._ff(), beta=self.beta_slope, robust_gain=self.robust_gain, lam=self.lam,
        ), env)


#: Diagnostic feedforward of the slack study (not a reading of the paper).
EXACT_START = "gravity_exact_start"


class _ExactStart:
    """Gravity feedforward, except the exact inverse dynamics at step k = 0.

    With the same initial state every trial, e_j(0) = e_dot_j(0) = y_j(0) = 0,
    so T_j(0) = T_{-1}(0): step 0 is never learnt.  This feedforward removes
    that one unlearnable step, to test whether it is what slackens the cables.
    """

    kind = EXACT_START

    def __init__(self, model, gravity):
        from cpmmc_gym.controllers.feedforward import Feedforward

        self._gravity = gravity
        self._exact = Feedforward(model, "inverse_dynamics")

    def __call__(self, info):
        return self._exact(info) if int(info["k"]) == 0 else self._gravity(info)


CONFIGURATIONS = {
    "paper": Configuration(
        name="paper",
        title="Paper as printed (eq. 99 gains, gravity T_{-1}, the env's default geometry)",
        gains="paper",
        why=(
            "The paper's law and gains exactly. Open points read as: T_{-1} = G(q_d) (gravity along the "
            "reference, so PD = ILC's trial 0), beta(j) = 1 + 0.2 j, E = 20 N m / 10 N (a tenth of the eq. 98 "
            "disturbance amplitudes), Lambda = 1 (y = e_dot + e, eq. 84), the luffing angle theta of the env's "
            "default geometry (the paper gives none)."
        ),
    ),
    "plant": Configuration(
        name="plant",
        title="Plant-scaled (omega = 2 rad/s gains tuned for 3 t, gravity T_{-1}, the env's default geometry)",
        gains="plant",
        omega=2.0,
        gain_payload_mass=LIGHT,
        why=(
            "Gains K_p = omega^2 I, K_d = 2 zeta omega I (zeta = 1) with I the diagonal of M at the start of "
            "the helix for the 3 t load (values in the table above), omega = 2 rad/s: a loop several times "
            "faster than eq. 99's on this plant, yet slow enough that PD alone leaves an error for the learning "
            "to remove (table below). The gains stay those of 3 t for 7 and 10 t, as in the paper (one set of "
            "gains for the sweep); gains re-scaled per load would make the closed loop mass-independent and hide "
            "the payload effect of Fig. 34. Gravity feedforward as T_{-1}, not the exact inverse dynamics: with "
            "it PD alone already tracks closely and there is little left to learn but the disturbance (slack "
            "study, row `id`). Geometry, beta, E and Lambda as in 'paper'. omega = 2 rad/s is the default of "
            "plant_scaled_gains and the value of MODEL.md's prototype, not a value searched for; the sensitivity "
            "table shows which conclusions depend on it and on theta."
        ),
    ),
}


# ----------------------------------------------------------------- running
def _make_env(cfg: Configuration, payload_mass: float, duration: float):
    import gymnasium as gym

    return gym.make("CPMMC-v0", disable_env_checker=True, **cfg.env_kwargs(payload_mass, duration))


def trial_summary(results) -> dict:
    """Per-trial lists of the metrics the report needs (one entry per trial)."""
    keys = (
        "max_load_error", "rms_load_error", "max_joint_error", "max_joint_velocity_error", "max_lateral_force",
        "max_cable_tension", "min_cable_tension", "max_power", "energy_used", "slack_events", "steps",
    )
    out = {k: [r.metrics[k] for r in results] for k in keys}
    # largest |applied control effort| per actuator [N m, N] (slewing torques of Figs. 29-31)
    out["max_abs_torque"] = [np.abs(r.log["tau"]).max(axis=0).tolist() if len(r.log["tau"]) else [0.0] * len(r.metrics["max_power"]) for r in results]
    out["termination_reason"] = [r.termination_reason for r in results]
    # when the slack steps happened: [first, last] step start time [s], or None
    out["slack_interval_s"] = [
        [float(r.log["t"][k[0]]), float(r.log["t"][k[-1]])] if (k := np.flatnonzero(r.log["slack"])).size else None
        for r in results
    ]
    return out


def _single(summary: dict) -> dict:
    return {k: v[0] for k, v in summary.items()}


def ideal_reference(env) -> dict:
    """What perfect tracking would need: the inverse dynamics along q_d (no disturbance)."""
    u = env.unwrapped
    ref = u.reference
    tau = u.model.inverse_dynamics(ref.q, ref.q_dot, ref.q_ddot)
    T = -tau[:, 3:6]
    G = u.model.gravity_vector(ref.q[0])
    return {
        # diagonal of M at the start of the helix [kg m^2, kg]: the inertia each joint's gains act on
        "inertia_diag": np.diag(u.model.mass_matrix(ref.q[0])).tolist(),
        # inverse dynamics minus gravity at t = 0 [N m, N]: what gravity feedforward misses at the start
        "start_inertial_torque": (tau[0] - G).tolist(),
        "min_cable_tension": T.min(axis=0).tolist(),
        "max_cable_tension": T.max(axis=0).tolist(),
        "negative_tension_steps": (T < 0).sum(axis=0).tolist(),
        "negative_tension_until_s": float(ref.t[np.flatnonzero((T < 0).any(axis=1))[-1]]) if (T < 0).any() else 0.0,
        "max_power": np.abs(tau * ref.q_dot).max(axis=0).tolist(),
        "max_abs_torque": np.abs(tau).max(axis=0).tolist(),
        # desired joint speeds [rad/s, m/s] and the load's climb rate [m/s]
        "max_abs_qdot": np.abs(ref.q_dot).max(axis=0).tolist(),
        "max_load_climb_rate": float(np.abs(ref.P_dot[:, 2]).max()),
        # the helix's angular rate about its axis [rad/s]: |a_xy| / |v_xy| of a uniform circle
        "helix_angular_rate": float(np.median(np.linalg.norm(ref.P_ddot[:, :2], axis=1)
                                              / np.linalg.norm(ref.P_dot[:, :2], axis=1))),
        "gravity": float(u.model.params.gravity),
    }


def run_configuration(cfg: Configuration, n_trials: int, seed: int, duration: float, bar=None, payloads=PAYLOADS):
    """PD (one trial) and ILC (``n_trials``) at every payload.  Returns (summary dict, logs dict)."""
    from cpmmc_gym.runner import run_trial, run_trials

    summary, logs = {}, {}
    for m in payloads:
        env = _make_env(cfg, m, duration)
        pd_res = run_trial(env, cfg.pd(env), seed=seed)
        if bar is not None:
            bar.update(1)
        ilc = cfg.ilc(env)
        ilc_res = run_trials(env, ilc, n_trials, seed=seed, progress=(lambda r: bar.update(1)) if bar is not None else None)
        # ILC trial 0 must be PD (same T_{-1}, beta(0) = 1, no sign term): check it on the logs
        d0 = float(np.abs(ilc_res[0].log["tau"] - pd_res.log["tau"]).max()) if len(pd_res.log["tau"]) else 0.0
        key = f"{int(m)}"
        summary[key] = {
            "payload_mass": m,
            "pd": _single(trial_summary([pd_res])),
            "ilc": trial_summary(ilc_res),
            "slack_events": {"pd": pd_res.metrics["slack_events"], "ilc": [r.metrics["slack_events"] for r in ilc_res]},
            "ilc_trial0_minus_pd_max_abs_tau": d0,
            "luffing_angle_deg": math.degrees(env.unwrapped.model.params.luffing_angle),
            "inverse_dynamics_reference": ideal_reference(env),
            "gains": {"kp": ilc.kp0.tolist(), "kd": ilc.kd0.tolist(), "robust_gain": ilc.robust_gain.tolist(),
                      "lam": ilc.lam.tolist()},
        }
        logs[key] = {"pd": pd_res.log, "ilc": [r.log for r in ilc_res]}
        env.close()
    return summary, logs


#: Sensitivity study (not in --quick): luffing angle x gain frequency, 3 t and 10 t; then the robust gain E.
SENSITIVITY_ANGLES = (70.0, 75.0)
SENSITIVITY_OMEGAS = (1.0, 2.0, 3.0)
#: multiples of the default E tried with the plant configuration (1 is the default, already in the grid)
SENSITIVITY_E_SCALES = (0.0, 10.0)


def _sensitivity_rows(cfg: Configuration, e_scale: float, n_trials, seed, duration, compare, bar, payloads):
    s, _ = run_configuration(cfg, n_trials, seed, duration, bar, payloads=payloads)
    rows = []
    for r in s.values():
        pd, il = r["pd"], r["ilc"]
        rows.append({
            "luffing_angle_deg": r["luffing_angle_deg"], "omega": cfg.omega, "robust_gain_scale": e_scale,
            "payload_mass": r["payload_mass"],
            "pd_max_load_error": pd["max_load_error"], "ilc_max_load_error": il["max_load_error"][compare],
            "pd_max_lateral_force": max(pd["max_lateral_force"]),
            "ilc_max_lateral_force": max(il["max_lateral_force"][compare]),
            "pd_max_winch_power": pd["max_power"][3:6], "ilc_max_winch_power": il["max_power"][compare][3:6],
            "pd_slack_events": pd["slack_events"], "ilc_slack_events": il["slack_events"][compare],
            "ideal_min_cable_tension": min(r["inverse_dynamics_reference"]["min_cable_tension"]),
            "ideal_negative_tension_until_s": r["inverse_dynamics_reference"]["negative_tension_until_s"],
            "ideal_negative_tension_steps": max(r["inverse_dynamics_reference"]["negative_tension_steps"]),
        })
    return rows


def sensitivity_runs() -> int:
    """Number of (configuration, payload) runs of :func:`run_sensitivity`."""
    return len(SENSITIVITY_ANGLES) * len(SENSITIVITY_OMEGAS) * 2 + len(SENSITIVITY_E_SCALES)


def run_sensitivity(n_trials: int, seed: int, duration: float, compare: int, bar=None) -> list[dict]:
    """How the plant configuration's conclusions depend on its free choices (theta, omega, E)."""
    from dataclasses import replace

    from cpmmc_gym.controllers import default_robust_gain

    rows = []
    base = CONFIGURATIONS["plant"]
    for deg in SENSITIVITY_ANGLES:
        for w in SENSITIVITY_OMEGAS:
            cfg = replace(base, name=f"theta{deg:g}_omega{w:g}", luffing_angle_deg=deg, omega=w)
            rows += _sensitivity_rows(cfg, 1.0, n_trials, seed, duration, compare, bar, (LIGHT, HEAVY))
    for scale in SENSITIVITY_E_SCALES:
        cfg = replace(base, name=f"E{scale:g}", robust_gain=tuple(scale * default_robust_gain(6)))
        rows += _sensitivity_rows(cfg, scale, n_trials, seed, duration, compare, bar, (LIGHT,))
    return rows


#: Slack study: (key, what changes, kind, overrides of ``plant``), all payloads, the same trials as the
#: main runs.  kind "law": a choice eqs. 82-84 leave open (beta, E, Lambda, T_{-1}, gains), a candidate for
#: ``plant``; "diagnostic": outside those choices, run only to locate the cause of the slack, never adopted.
SLACK_STUDY = (
    ("beta0.02", "beta(j) = 1 + 0.02 j (slow learning)", "law", {"beta_slope": 0.02}),
    ("beta1", "beta(j) = 1 + j (fast learning)", "law", {"beta_slope": 1.0}),
    ("omega1", "omega = 1 rad/s", "law", {"omega": 1.0}),
    ("omega4", "omega = 4 rad/s", "law", {"omega": 4.0}),
    ("zeta2", "zeta = 2 (K_d doubled)", "law", {"zeta": 2.0}),
    ("lam10", "Lambda = 10 1/s", "law", {"lam": 10.0}),
    ("E10", "E x 10", "law", {"robust_gain_scale": 10.0}),
    ("id", "T_{-1} = inverse dynamics along q_d", "law", {"feedforward": "inverse_dynamics"}),
    ("id_beta1", "T_{-1} = inverse dynamics, beta(j) = 1 + j", "law",
     {"feedforward": "inverse_dynamics", "beta_slope": 1.0}),
    ("id_paper", "T_{-1} = inverse dynamics, eq. 99 gains", "law", {"feedforward": "inverse_dynamics", "gains": "paper"}),
    ("exact_start", "gravity T_{-1} but exact inverse dynamics at step 0 only", "diagnostic",
     {"feedforward": EXACT_START}),
    ("theta85", "theta = 85 deg (geometry)", "diagnostic", {"luffing_angle_deg": 85.0}),
)
#: Long run: ``plant`` at 3 t for more trials than the paper shows, with these beta slopes / feedforwards.
LONG_RUN_TRIALS = 30
LONG_RUN = (
    ("plant", "`plant` (beta(j) = 1 + 0.2 j)", {}),
    ("beta_flat", "beta(j) = 1 + 1e-6 j (practically constant)", {"beta_slope": 1e-6}),
    ("id", "T_{-1} = inverse dynamics, beta(j) = 1 + 0.2 j", {"feedforward": "inverse_dynamics"}),
)


def _variant(base: Configuration, key: str, overrides: dict) -> Configuration:
    from dataclasses import replace

    from cpmmc_gym.controllers import default_robust_gain

    kw = dict(overrides)
    scale = kw.pop("robust_gain_scale", None)
    if scale is not None:
        kw["robust_gain"] = tuple(scale * default_robust_gain(6))
    return replace(base, name=key, **kw)


def slack_row(key: str, label: str, kind: str, cfg_summary: dict, compare: int) -> dict:
    """One row of the slack study: slack steps, minimum tensions, errors and the claims of one configuration."""
    per = {}
    for m, r in cfg_summary.items():
        per[m] = {
            "pd_slack": r["slack_events"]["pd"],
            "ilc_slack": r["slack_events"]["ilc"],
            "pd_min_tension": min(r["pd"]["min_cable_tension"]),
            "ilc_min_tension": min(min(x) for x in r["ilc"]["min_cable_tension"]),
            "pd_max_load_error": r["pd"]["max_load_error"],
            "ilc_max_load_error": r["ilc"]["max_load_error"][compare],
            "slack_interval_s": r["ilc"]["slack_interval_s"][compare],
            "pd_winch_power": r["pd"]["max_power"][3:6],
            "ilc_winch_power": r["ilc"]["max_power"][compare][3:6],
            "ideal_min_tension": min(r["inverse_dynamics_reference"]["min_cable_tension"]),
            "luffing_angle_deg": r["luffing_angle_deg"],
        }
    ch = checks(cfg_summary, compare)
    flat = {}
    for k, v in ch.items():
        if isinstance(v, dict):
            flat.update({f"{k}@{m}": b for m, b in v.items()})
        else:
            flat[k] = v
    taut = all(p["pd_slack"] == 0 and not any(p["ilc_slack"]) for p in per.values())
    return {"key": key, "label": label, "kind": kind, "payloads": per, "checks": ch,
            "failed_checks": [k for k, b in flat.items() if not b], "n_checks": len(flat),
            "all_taut": taut, "all_checks": all(flat.values())}


def run_slack_study(plant_summary: dict, n_trials: int, seed: int, duration: float, compare: int, bar=None) -> list[dict]:
    """Every :data:`SLACK_STUDY` variant of ``plant`` (the first row is ``plant`` itself, from its main run)."""
    base = CONFIGURATIONS["plant"]
    rows = [slack_row("plant", "`plant` as above", "law", plant_summary, compare)]
    for key, label, kind, overrides in SLACK_STUDY:
        s, _ = run_configuration(_variant(base, key, overrides), n_trials, seed, duration, bar)
        rows.append(slack_row(key, label, kind, s, compare))
    return rows


def run_long(seed: int, duration: float, bar=None) -> list[dict]:
    """:data:`LONG_RUN`: 3 t, :data:`LONG_RUN_TRIALS` ILC trials; per-trial max load error and slack steps."""
    from cpmmc_gym.runner import run_trials

    rows = []
    for key, label, overrides in LONG_RUN:
        cfg = _variant(CONFIGURATIONS["plant"], key, overrides)
        env = _make_env(cfg, LIGHT, duration)
        res = run_trials(env, cfg.ilc(env), LONG_RUN_TRIALS, seed=seed,
                         progress=(lambda r: bar.update(1)) if bar is not None else None)
        env.close()
        rows.append({"key": key, "label": label, "payload_mass": LIGHT,
                     "max_load_error": [r.metrics["max_load_error"] for r in res],
                     "slack_events": [r.metrics["slack_events"] for r in res],
                     "beta": [1.0 + cfg.beta_slope * j for j in range(len(res))]})
    return rows


def checks(cfg_summary: dict, compare: int) -> dict:
    """The claims the reproduction must show (MODEL.md s. 8), evaluated on one configuration.

    Per-payload claims map the payload key ("3000", ...) to a bool; the paper
    makes them for 3 t (light duty), we check every load.
    """
    per_payload = {
        "ilc_error_falls_every_trial": {},
        "ilc_error_at_compare_trial_at_most_pd_over_5": {},
        "ilc_lateral_force_below_pd": {},
        "ilc_peak_winch_power_below_pd": {},
    }
    for key, run in cfg_summary.items():
        errs = run["ilc"]["max_load_error"]
        pd = run["pd"]
        il_lat = run["ilc"]["max_lateral_force"][compare]
        il_pow = run["ilc"]["max_power"][compare][3:6]
        per_payload["ilc_error_falls_every_trial"][key] = bool(all(b < a for a, b in zip(errs, errs[1:])))
        per_payload["ilc_error_at_compare_trial_at_most_pd_over_5"][key] = bool(errs[compare] <= pd["max_load_error"] / 5.0)
        per_payload["ilc_lateral_force_below_pd"][key] = bool(all(a < b for a, b in zip(il_lat, pd["max_lateral_force"])))
        per_payload["ilc_peak_winch_power_below_pd"][key] = bool(all(a < b for a, b in zip(il_pow, pd["max_power"][3:6])))
    sweep = [cfg_summary[f"{int(m)}"]["ilc"]["max_load_error"][compare] for m in PAYLOADS if f"{int(m)}" in cfg_summary]
    out = dict(per_payload)
    out["ilc_max_load_error_grows_with_payload"] = bool(all(b > a for a, b in zip(sweep, sweep[1:])))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.reproduce_paper", description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0, help="seed of each experiment's first reset (default 0)")
    p.add_argument("--trials", type=int, default=8, help=f"ILC trials per run, > {COMPARE_TRIAL} (default 8)")
    p.add_argument("--out", type=Path, default=Path("results/paper"), help="output directory")
    p.add_argument("--quick", action="store_true", help="tiny smoke run: 0.2 s trials, 1 ILC trial, no sensitivity")
    args = p.parse_args(argv)
    start = time.perf_counter()
    if args.quick:
        n_trials, duration, compare = 1, 0.2, 0
    else:
        n_trials, duration, compare = args.trials, 4.0, COMPARE_TRIAL
        if n_trials <= COMPARE_TRIAL:
            p.error(f"--trials must be > {COMPARE_TRIAL} (the paper's comparisons are at trial {COMPARE_TRIAL})")
    command = "python -m baselines.reproduce_paper " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"{command.strip()}\nseed = {args.seed}, ILC trials = {n_trials}, trial length = {duration} s", flush=True)

    import matplotlib

    matplotlib.use("Agg")
    from tqdm import tqdm

    from . import paper_figures, report

    per_cfg = len(PAYLOADS) * (n_trials + 1)
    sens = 0 if args.quick else (sensitivity_runs() + len(SLACK_STUDY) * len(PAYLOADS)) * (n_trials + 1) + len(LONG_RUN) * LONG_RUN_TRIALS
    summaries, all_logs = {}, {}
    with tqdm(total=len(CONFIGURATIONS) * per_cfg + sens, unit="trial", desc="reproduce", file=sys.stdout) as bar:
        for name, cfg in CONFIGURATIONS.items():
            bar.set_postfix_str(name)
            summaries[name], all_logs[name] = run_configuration(cfg, n_trials, args.seed, duration, bar)
        sensitivity, slack_study, long_run = [], [], []
        if not args.quick:
            bar.set_postfix_str("sensitivity")
            sensitivity = run_sensitivity(n_trials, args.seed, duration, compare, bar)
            bar.set_postfix_str("slack study")
            slack_study = run_slack_study(summaries["plant"], n_trials, args.seed, duration, compare, bar)
            bar.set_postfix_str("long run")
            long_run = run_long(args.seed, duration, bar)
    sim_time = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    metrics = {
        "command": command.strip(),
        "seed": args.seed,
        "quick": bool(args.quick),
        "trials": n_trials,
        "compare_trial": compare,
        "duration_s": duration,
        "payloads_kg": list(PAYLOADS),
        "env_kwargs": ENV_KWARGS,
        "schema": (
            "configurations.<name>.payloads.<kg>.ilc.<metric> is a list over trials (trial 0 first); "
            ".pd.<metric> is the single PD trial's value. Maxima are over the trial of |.|: joint errors "
            "[rad, m], velocity errors [rad/s, m/s], lateral forces and cable tensions [N] (tension = -winch "
            "force incl. disturbance), powers |tau q_dot| [W] of the applied control, max_abs_torque [N m, N]."
        ),
        "configurations": {
            name: {
                "settings": asdict(cfg),
                "payloads": summaries[name],
                "checks": checks(summaries[name], compare),
            }
            for name, cfg in CONFIGURATIONS.items()
        },
        "sensitivity": sensitivity,
        "slack_study": slack_study,
        "long_run": long_run,
        "cpu_count": os.cpu_count(),
    }
    figures = paper_figures.make_all(all_logs, summaries, compare, args.out)
    wall = time.perf_counter() - start
    metrics["wall_time_s"] = round(wall, 2)
    metrics["simulation_time_s"] = round(sim_time, 2)
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    (args.out / "report.md").write_text(report.render(metrics, figures))
    wall = time.perf_counter() - start
    for name in CONFIGURATIONS:
        light = summaries[name][f"{int(LIGHT)}"]
        errs = ", ".join(f"{e:.3f}" for e in light["ilc"]["max_load_error"])
        print(f"[{name}] 3 t max load error: PD {light['pd']['max_load_error']:.3f} m; ILC per trial {errs} m")
    print(f"wrote {args.out}/metrics.json, report.md and {len(figures)} figures")
    print(f"total wall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
