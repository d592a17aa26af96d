"""The studies around the ``plant`` configuration (not in ``--quick``), each a list of rows for ``metrics.json``.

* sensitivity: luffing angle theta x gain frequency omega, then the robust gain E;
* slack study: can any choice the paper leaves open keep every cable taut and still show its claims?
* long run: more ILC trials than the paper shows, at 3 t.
"""

from __future__ import annotations

from dataclasses import replace

from .claims import checks, flat_checks
from .configs import CONFIGURATIONS, EXACT_START, HEAVY, LIGHT, PAYLOADS, Configuration, variant
from .runs import SUMMARY_SLACK, make_env, progress_callback, run_configuration, slack_steps

#: Sensitivity study: luffing angle [deg] x gain frequency [rad/s], at LIGHT and HEAVY.
SENSITIVITY_ANGLES = (70.0, 75.0)
SENSITIVITY_OMEGAS = (1.0, 2.0, 3.0)
SENSITIVITY_PAYLOADS = (LIGHT, HEAVY)
#: Multiples of the default E tried with ``plant`` at LIGHT (1, the default, is already in the grid).
SENSITIVITY_E_SCALES = (0.0, 10.0)
SENSITIVITY_E_PAYLOADS = (LIGHT,)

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

#: A learning curve diverges when its last error exceeds this multiple of its smallest (the long run's test).
DIVERGENCE_FACTOR = 2.0
#: Long run: ``plant`` at LIGHT for more trials than the paper shows, with these beta slopes / feedforwards.
LONG_RUN_TRIALS = 30
LONG_RUN = (
    ("plant", "`plant` (beta(j) = 1 + 0.2 j)", {}),
    ("beta_flat", "beta(j) = 1 + 1e-6 j (practically constant)", {"beta_slope": 1e-6}),
    ("id", "T_{-1} = inverse dynamics, beta(j) = 1 + 0.2 j", {"feedforward": "inverse_dynamics"}),
)


def study_trials(n_trials: int) -> int:
    """Trials run by all three studies (for a progress bar), with ``n_trials`` ILC trials per run."""
    per_run = n_trials + 1  # one PD trial and the ILC's
    sensitivity = len(SENSITIVITY_ANGLES) * len(SENSITIVITY_OMEGAS) * len(SENSITIVITY_PAYLOADS) \
        + len(SENSITIVITY_E_SCALES) * len(SENSITIVITY_E_PAYLOADS)
    return (sensitivity + len(SLACK_STUDY) * len(PAYLOADS)) * per_run + len(LONG_RUN) * LONG_RUN_TRIALS


# ------------------------------------------------------------------ sensitivity
def _sensitivity_row(cfg: Configuration, e_scale: float, run: dict, compare: int) -> dict:
    pd, il, ideal = run["pd"], run["ilc"], run["inverse_dynamics_reference"]
    return {
        "luffing_angle_deg": run["luffing_angle_deg"], "omega": cfg.omega, "robust_gain_scale": e_scale,
        "payload_mass": run["payload_mass"],
        "pd_max_load_error": pd["max_load_error"], "ilc_max_load_error": il["max_load_error"][compare],
        "pd_max_lateral_force": max(pd["max_lateral_force"]),
        "ilc_max_lateral_force": max(il["max_lateral_force"][compare]),
        "pd_max_winch_power": pd["max_power"][3:6], "ilc_max_winch_power": il["max_power"][compare][3:6],
        f"pd_{SUMMARY_SLACK}": pd[SUMMARY_SLACK], f"ilc_{SUMMARY_SLACK}": il[SUMMARY_SLACK][compare],
        "ideal_min_cable_tension": min(ideal["min_cable_tension"]),
        "ideal_negative_tension_until_s": ideal["negative_tension_until_s"],
        "ideal_negative_tension_steps": max(ideal["negative_tension_steps"]),
    }


def _sensitivity_rows(cfg: Configuration, e_scale: float, payloads: tuple[float, ...], n_trials: int, seed: int,
                      duration: float, compare: int, bar) -> list[dict]:
    summary, _ = run_configuration(cfg, n_trials, seed, duration, bar, payloads=payloads)
    return [_sensitivity_row(cfg, e_scale, run, compare) for run in summary.values()]


def run_sensitivity(n_trials: int, seed: int, duration: float, compare: int, bar=None) -> list[dict]:
    """How the ``plant`` configuration's conclusions depend on its free choices (theta, omega, E)."""
    base = CONFIGURATIONS["plant"]
    rows = []
    for deg in SENSITIVITY_ANGLES:
        for w in SENSITIVITY_OMEGAS:
            cfg = replace(base, name=f"theta{deg:g}_omega{w:g}", luffing_angle_deg=deg, omega=w)
            rows += _sensitivity_rows(cfg, 1.0, SENSITIVITY_PAYLOADS, n_trials, seed, duration, compare, bar)
    for scale in SENSITIVITY_E_SCALES:
        cfg = variant(base, f"E{scale:g}", {"robust_gain_scale": scale})
        rows += _sensitivity_rows(cfg, scale, SENSITIVITY_E_PAYLOADS, n_trials, seed, duration, compare, bar)
    return rows


# ------------------------------------------------------------------ slack study
def _slack_payload_row(run: dict, compare: int) -> dict:
    pd, il = run["pd"], run["ilc"]
    return {
        "pd_slack": run[SUMMARY_SLACK]["pd"],
        "ilc_slack": run[SUMMARY_SLACK]["ilc"],
        "pd_min_tension": min(pd["min_cable_tension"]),
        "ilc_min_tension": min(min(x) for x in il["min_cable_tension"]),
        "pd_max_load_error": pd["max_load_error"],
        "ilc_max_load_error": il["max_load_error"][compare],
        "slack_interval_s": il["slack_interval_s"][compare],
        "pd_winch_power": pd["max_power"][3:6],
        "ilc_winch_power": il["max_power"][compare][3:6],
        "ideal_min_tension": min(run["inverse_dynamics_reference"]["min_cable_tension"]),
        "luffing_angle_deg": run["luffing_angle_deg"],
    }


def slack_row(key: str, label: str, kind: str, cfg_summary: dict, compare: int) -> dict:
    """One row of the slack study: slack steps, minimum tensions, errors and the claims of one configuration."""
    per = {m: _slack_payload_row(run, compare) for m, run in cfg_summary.items()}
    ch = checks(cfg_summary, compare)
    flat = flat_checks(ch)
    taut = all(p["pd_slack"] == 0 and not any(p["ilc_slack"]) for p in per.values())
    return {"key": key, "label": label, "kind": kind, "payloads": per, "checks": ch,
            "failed_checks": [k for k, b in flat.items() if not b], "n_checks": len(flat),
            "all_taut": taut, "all_checks": all(flat.values())}


def run_slack_study(plant_summary: dict, n_trials: int, seed: int, duration: float, compare: int,
                    bar=None) -> list[dict]:
    """Every :data:`SLACK_STUDY` variant of ``plant`` (the first row is ``plant`` itself, from its main run)."""
    base = CONFIGURATIONS["plant"]
    rows = [slack_row("plant", "`plant` as above", "law", plant_summary, compare)]
    for key, label, kind, overrides in SLACK_STUDY:
        summary, _ = run_configuration(variant(base, key, overrides), n_trials, seed, duration, bar)
        rows.append(slack_row(key, label, kind, summary, compare))
    return rows


def slack_verdict(rows: list[dict]) -> dict:
    """Which rows of the slack study are taut, meet every claim, or both (law rows and diagnostics apart)."""
    law = [r for r in rows if r["kind"] == "law"]
    return {
        "law": [r["key"] for r in law],
        "taut_law": [r["key"] for r in law if r["all_taut"]],
        "all_checks_law": [r["key"] for r in law if r["all_checks"]],
        "candidates": [r["key"] for r in law if r["all_taut"] and r["all_checks"]],
        "taut_diagnostic": [r["key"] for r in rows if r["kind"] != "law" and r["all_taut"]],
    }


# ------------------------------------------------------------------ long run
def run_long(seed: int, duration: float, bar=None) -> list[dict]:
    """:data:`LONG_RUN`: LIGHT, :data:`LONG_RUN_TRIALS` ILC trials; per-trial max load error and slack steps."""
    from cpmmc_gym.runner import run_trials

    rows = []
    for key, label, overrides in LONG_RUN:
        cfg = variant(CONFIGURATIONS["plant"], key, overrides)
        env = make_env(cfg, LIGHT, duration)
        res = run_trials(env, cfg.ilc(env), LONG_RUN_TRIALS, seed=seed, progress=progress_callback(bar))
        env.close()
        rows.append({"key": key, "label": label, "payload_mass": LIGHT,
                     "max_load_error": [r.metrics["max_load_error"] for r in res],
                     SUMMARY_SLACK: [slack_steps(r) for r in res],
                     "beta": [1.0 + cfg.beta_slope * j for j in range(len(res))]})
    return rows


def diverges(errors: list[float]) -> bool:
    """The learning curve ends far above its best trial by more than :data:`DIVERGENCE_FACTOR`."""
    return errors[-1] > DIVERGENCE_FACTOR * min(errors)
