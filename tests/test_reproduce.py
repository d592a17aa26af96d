"""The paper reproduction (baselines.reproduce_paper and baselines.reproduction) in its --quick form, and its report."""

from __future__ import annotations

import re

import json
import sys
from pathlib import Path

import numpy as np
import pytest

# baselines/ is a directory of scripts at the repository root, not part of the installed package
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from baselines import reproduce_paper  # noqa: E402
from baselines.reproduction.claims import checks  # noqa: E402
from baselines.reproduction.comparison import comparison_rows, comparison_spec  # noqa: E402
from baselines.reproduction.configs import CONFIGURATIONS, EXACT_START, variant  # noqa: E402
from baselines.reproduction.paper_values import PAPER  # noqa: E402

REQUIRED = (
    "max_load_error", "max_joint_error", "max_joint_velocity_error", "max_lateral_force", "max_cable_tension",
    "max_power", "slack_events",
)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert reproduce_paper.main(["--quick", "--out", str(out), "--seed", "3"]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_quick_run_writes_metrics_with_required_keys(quick_run):
    out, metrics = quick_run
    assert metrics["seed"] == 3 and metrics["quick"] is True
    # the code that made them: HEAD of this checkout (None outside a git checkout)
    assert metrics["git_commit"] is None or len(metrics["git_commit"]) == 40
    assert metrics["git_dirty"] in (None, True, False)
    assert set(metrics["configurations"]) == {"paper", "plant", "plant_elastic"}
    for cfg in metrics["configurations"].values():
        assert set(cfg["payloads"]) == {"3000", "7000", "10000"}
        for run in cfg["payloads"].values():
            for key in REQUIRED:
                assert key in run["ilc"], key
                assert key in run["pd"], key
                assert len(run["ilc"][key]) == metrics["trials"]  # one entry per trial
            assert len(run["ilc"]["max_joint_error"][0]) == 6 and len(run["pd"]["max_power"]) == 6
            assert "pd" in run["slack_events"] and "ilc" in run["slack_events"]
            assert run["ilc_trial0_minus_pd_max_abs_tau"] == 0.0  # ILC trial 0 is PD
        assert set(cfg["checks"]["ilc_error_falls_every_trial"]) == {"3000", "7000", "10000"}
        assert isinstance(cfg["checks"]["ilc_max_load_error_grows_with_payload"], bool)
    assert (out / "report.md").exists()
    # ten figures per configuration, and the elastic plant beside its rigid twin
    assert len(list(out.glob("*.png"))) == 10 * len(metrics["configurations"]) + 1
    assert (out / "plant_elastic_vs_plant.png").exists()


def test_report_fills_every_row(quick_run):
    out, metrics = quick_run
    rows = comparison_rows(metrics)
    assert len(rows) == len(comparison_spec()) == 51  # every number of docs/model.md s. 8
    for row in rows:
        assert len(row) == 4 + 2 * len(metrics["configurations"])
        assert all(cell.strip() and cell != "n/a" for cell in row), row
    text = (out / "report.md").read_text()
    section = text.split("## Every figure the paper reports, beside ours")[1].split("\n## ")[0]
    table = [line for line in section.splitlines() if line.startswith("| ") and "quantity" not in line]
    assert len(table) == 51
    for line in table:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        assert len(cells) == 4 + 2 * len(metrics["configurations"]) and all(cells), line
    assert metrics["command"] in text and "seed 3" in text


# docs/model.md section 8 as written there (a second, independent transcription of the paper's figures).
MODEL_MD_SECTION_8 = """
- ILC after 5 iterations, max joint errors: cables 0.027, 0.025, 0.024 m;
  slewing 0.0046, 0.0038, 0.0015 rad (Figs. 12-13).
- Max velocity errors fall from 0.9534, 0.8023, 0.7885 to 0.08912, 0.1233,
  0.08507 m/s (cables) and from 0.0926, 0.1039, 0.0883 to 0.0092, 0.0131,
  0.0122 rad/s (slewing) (Figs. 20-21).
- Lateral forces on the three cranes, 3 t load, 5th iteration: PD 250.39,
  348.76, 307.84 N; robust ILC 78.08, 47.56, 43.27 N (Figs. 24-25).
- Max cable forces, 5th iteration: 7.301e4, 7.451e4, 7.058e4 N (10 t);
  3.744e4, 3.171e4, 3.056e4 N (3 t). Max slewing torques: 3536, 2991, 3272 N m
  (10 t); 2411, 2909, 3220 N m (3 t) (Figs. 26-31).
- Max driving power (Table 2), winches 1-3 then slewing motors 1-3, kW:
  robust ILC 28.88, 26.74, 30.76, 4.71, 6.10, 6.39; PD 45.85, 56.39, 38.71,
  7.99, 6.65, 12.81.
- Max load position error vs payload (Fig. 34): 0.0550, 0.1336, 0.2024 m for
  3, 7, 10 t.
"""


def test_paper_values_match_model_md_section_8():
    """Every number of the report's paper column is one docs/model.md s. 8 gives, and none is missing."""
    labels = r"\(Figs?\. [0-9-]+\)|Table 2|winches 1-3|motors 1-3|5th iteration|after 5|3, 7, 10 t|(?<![\d.])(?:3|7|10) t\b"
    text = re.sub(labels, "", MODEL_MD_SECTION_8)
    quoted = sorted(float(x) for x in re.findall(r"(?<![\w.])\d+(?:\.\d+)?(?:e\d+)?", text))
    ours = sorted(float(v) for values in PAPER.values() for v in values)
    assert ours == quoted
    # and in the right slots (the reading of Table 2 into our order: slewing first)
    assert PAPER["power_ilc"][3:] == [28.88, 26.74, 30.76] and PAPER["power_pd"][:3] == [7.99, 6.65, 12.81]
    assert PAPER["joint_error"][3:] == [0.027, 0.025, 0.024]


def test_too_few_trials_is_an_error(tmp_path):
    with pytest.raises(SystemExit):
        reproduce_paper.main(["--trials", "3", "--out", str(tmp_path)])


def test_quick_run_uses_the_env_default_geometry(quick_run):
    from cpmmc_gym import CPMMCParams
    import math

    out, metrics = quick_run
    default = math.degrees(CPMMCParams().luffing_angle)
    for cfg in metrics["configurations"].values():
        assert cfg["settings"]["luffing_angle_deg"] is None  # no override: the env's default
        for run in cfg["payloads"].values():
            assert run["luffing_angle_deg"] == pytest.approx(default)
    text = (out / "report.md").read_text()
    n = len(metrics["configurations"])
    assert "| luffing_angle_deg |" + f" {default:g} (env default) |" * n in text
    assert "70 (env default)" not in text and "env's 70" not in text and "env's default theta = 70" not in text


def _summary(errs_by_mass, pd_err=1.0, il_lat=1.0, pd_lat=2.0, il_pow=1.0, pd_pow=2.0):
    """A minimal configuration summary for checks(): ILC max load errors per trial for each payload."""
    out = {}
    for m, errs in errs_by_mass.items():
        n = len(errs)
        out[m] = {
            "pd": {"max_load_error": pd_err, "max_lateral_force": [pd_lat] * 3, "max_power": [pd_pow] * 6},
            "ilc": {"max_load_error": errs, "max_lateral_force": [[il_lat] * 3] * n, "max_power": [[il_pow] * 6] * n},
        }
    return out


def test_checks_on_synthetic_summaries():
    good = _summary({"3000": [1.0, 0.5, 0.1], "7000": [1.0, 0.6, 0.15], "10000": [1.0, 0.7, 0.19]})
    ch = checks(good, 2)
    assert all(ch["ilc_error_falls_every_trial"].values())
    assert all(ch["ilc_error_at_compare_trial_at_most_pd_over_5"].values())
    assert all(ch["ilc_lateral_force_below_pd"].values()) and all(ch["ilc_peak_winch_power_below_pd"].values())
    assert ch["ilc_max_load_error_grows_with_payload"] is True
    bad = _summary({"3000": [1.0, 1.1, 0.3], "7000": [1.0, 0.6, 0.2], "10000": [1.0, 0.7, 0.1]}, il_pow=3.0)
    ch = checks(bad, 2)
    assert ch["ilc_error_falls_every_trial"] == {"3000": False, "7000": True, "10000": True}
    assert ch["ilc_error_at_compare_trial_at_most_pd_over_5"]["3000"] is False
    assert not any(ch["ilc_peak_winch_power_below_pd"].values())
    assert ch["ilc_max_load_error_grows_with_payload"] is False


def _slack_row(key, kind, slack, ok):
    per = {m: {"pd_slack": 0, "ilc_slack": [0, slack], "pd_min_tension": 1.0, "ilc_min_tension": -1.0 if slack else 1.0,
               "pd_max_load_error": 0.4, "ilc_max_load_error": 0.01, "slack_interval_s": [0.1, 0.2] if slack else None,
               "pd_winch_power": [2.0] * 3, "ilc_winch_power": [1.0] * 3, "ideal_min_tension": 1.0,
               "luffing_angle_deg": 75.0} for m in ("3000", "7000", "10000")}
    return {"key": key, "label": key, "kind": kind, "payloads": per, "checks": {},
            "failed_checks": [] if ok else ["ilc_peak_winch_power_below_pd@3000"], "n_checks": 13,
            "all_taut": slack == 0, "all_checks": ok}


def test_slack_verdict_and_findings_follow_the_rows():
    from baselines.reproduction.study_findings import slack_findings
    from baselines.reproduction.studies import slack_verdict

    rows = [_slack_row("plant", "law", 5, True), _slack_row("id", "law", 0, False), _slack_row("theta85", "diagnostic", 0, True)]
    v = slack_verdict(rows)
    assert v["candidates"] == [] and v["taut_law"] == ["id"] and v["taut_diagnostic"] == ["theta85"]
    metrics = {"slack_study": rows, "compare_trial": 1, "trials": 2}
    text = "\n".join(slack_findings(metrics))
    assert text.startswith("* **No.**") and "`id` (fails: winch power < PD (3 t))" in text
    rows.append(_slack_row("good", "law", 0, True))
    v = slack_verdict(rows)
    assert v["candidates"] == ["good"]
    assert "\n".join(slack_findings(metrics)).startswith("* **Yes**: `good`")


def test_exact_start_feedforward_is_exact_at_step_0_only():
    import gymnasium as gym
    import numpy as np

    cfg = variant(CONFIGURATIONS["plant"], "exact_start", {"feedforward": EXACT_START})
    env = gym.make("CPMMC-v0", disable_env_checker=True, **cfg.env_kwargs(3000.0, 0.05))
    u = env.unwrapped
    pd, ilc = cfg.pd(env), cfg.ilc(env)
    ref = u.reference
    for k in (0, 1):
        info = {"k": k, "q_desired": ref.q[k], "qdot_desired": ref.q_dot[k], "qddot_desired": ref.q_ddot[k]}
        want = (u.model.inverse_dynamics(ref.q[k], ref.q_dot[k], ref.q_ddot[k]) if k == 0
                else u.model.gravity_vector(ref.q[k]))
        np.testing.assert_allclose(pd.feedforward(info), want)
        np.testing.assert_allclose(ilc.feedforward(info), want)
    env.close()


def _comparison_row(group_part: str, item: str):
    (row,) = [r for r in comparison_spec() if group_part in r.group and r.item == item]
    return row


def test_comparison_rows_read_the_slot_their_label_names():
    """Hand-picked rows read the payload, controller, trial and joint their labels name (ours in SI, kW for power)."""
    n, compare = 3, 2

    def run(mass):
        # every value encodes where it sits: mass, trial (PD: -1) and index
        per = lambda trial: [mass + 10.0 * trial + i for i in range(6)]  # noqa: E731
        pd = {k: per(-1) for k in ("max_joint_velocity_error", "max_lateral_force", "max_power", "max_cable_tension")}
        ilc = {k: [per(j) for j in range(n)] for k in ("max_joint_velocity_error", "max_lateral_force",
                                                        "max_power", "max_cable_tension", "max_abs_torque")}
        ilc["max_load_error"] = [mass + 10.0 * j for j in range(n)]
        return {"pd": pd, "ilc": ilc}

    payloads = {"3000": run(3000.0), "7000": run(7000.0), "10000": run(10000.0)}
    cases = {
        ("velocity error, ILC first iteration", "l_1"): 3000.0 + 0 + 3,
        ("velocity error, ILC 5th iteration", "phi_2"): 3000.0 + 10 * compare + 1,
        ("lateral force, PD", "crane 3"): 3000.0 - 10 + 2,
        ("cable force, ILC 5th iteration, 10 t", "cable 1"): 10000.0 + 10 * compare + 0,
        ("slewing torque, ILC 5th iteration, 3 t", "motor 2"): 3000.0 + 10 * compare + 1,
        ("driving power, PD", "winch 1"): (3000.0 - 10 + 3) / 1e3,
        ("driving power, robust ILC", "slewing 3"): (3000.0 + 10 * compare + 2) / 1e3,
        ("load position error", "7 t"): 7000.0 + 10 * compare,
    }
    for (group, item), want in cases.items():
        assert _comparison_row(group, item).ours(payloads, compare) == pytest.approx(want), (group, item)


def test_run_settings_reject_bad_input():
    from baselines.reproduction.pipeline import RunSettings

    with pytest.raises(ValueError, match="n_trials must be > 5"):
        RunSettings.full(0, 5)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        RunSettings.full(-1, 8)
    with pytest.raises(ValueError, match=r"compare must be in \[0, n_trials - 1\] = \[0, 0\]"):
        RunSettings(0, 1, 0.2, 1)
    for duration in (float("nan"), float("inf"), 0.0, True):
        with pytest.raises(ValueError, match="duration must be a finite number of seconds > 0"):
            RunSettings(0, 1, duration, 0)
    with pytest.raises(TypeError, match="n_trials must be an int"):
        RunSettings(0, 2.0, 0.2, 0)
    assert RunSettings.full(0, 6).compare == 5 and RunSettings.smoke(0).quick


def test_negative_seed_is_an_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        reproduce_paper.main(["--seed", "-1", "--quick", "--out", str(tmp_path)])
    assert "--seed must be >= 0" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written before the arguments are checked


def test_report_states_the_numba_cache_state_of_its_run(quick_run):
    out, metrics = quick_run
    assert metrics["numba_cache"] in ("warm", "cold")
    text = (out / "report.md").read_text()
    other = {"warm": "cold", "cold": "warm"}[metrics["numba_cache"]]
    assert f", {metrics['numba_cache']} numba cache (" in text and f"{other} numba cache (" not in text.split("\n")[2]


ROPE_KEYS = ("slack_duration", "snap_events", "total_snap_events", "peak_dynamic_tension",
             "max_peak_dynamic_tension", "quasi_static_tension", "dynamic_amplification", "max_dynamic_amplification")


def _runs_of(run):
    """PD's trial and every ILC trial of one run summary, as dicts of one trial's values."""
    n = len(run["ilc"]["max_load_error"])
    return [run["pd"]] + [{k: v[j] for k, v in run["ilc"].items()} for j in range(n)]


def test_configurations_choose_their_plant_in_env_kwargs():
    for name, cfg in CONFIGURATIONS.items():
        kw = cfg.env_kwargs(3000.0, 0.2)
        if cfg.cable == "rigid":
            assert "cable" not in kw, name  # the rigid runs are those of before: the env's default plant
        else:
            assert kw["cable"] == cfg.cable == "elastic" and cfg.rigid_twin in CONFIGURATIONS, name
    el, rigid = CONFIGURATIONS["plant_elastic"], CONFIGURATIONS["plant"]
    same = ("gains", "omega", "zeta", "gain_payload_mass", "luffing_angle_deg", "feedforward", "beta_slope",
            "robust_gain", "lam")
    assert all(getattr(el, f) == getattr(rigid, f) for f in same)  # the rigid model's controllers and gains


def test_quick_run_writes_the_elastic_plant_keys(quick_run):
    out, metrics = quick_run
    cfgs = metrics["configurations"]
    assert cfgs["plant_elastic"]["settings"]["cable"] == "elastic"
    assert cfgs["plant_elastic"]["settings"]["rigid_twin"] == "plant"
    for name, cfg in cfgs.items():
        for run in cfg["payloads"].values():
            if cfg["settings"]["cable"] == "rigid":
                assert not set(ROPE_KEYS) & (set(run["pd"]) | set(run["ilc"])) and "rope" not in run, name
                continue
            assert run["rope"]["rope_stiffness"] > 0 and run["rope"]["winch_mass"] > 0
            assert run["rope"]["rope_damping"] >= 0 and run["rope"]["n_substeps"] >= 1
            assert run["gains"] == cfgs["plant"]["payloads"][str(int(run["payload_mass"]))]["gains"]
            for key in ROPE_KEYS:
                assert key in run["pd"] and len(run["ilc"][key]) == metrics["trials"], key
            for j, trial in enumerate(_runs_of(run)):
                peak, qs = np.asarray(trial["peak_dynamic_tension"]), np.asarray(trial["quasi_static_tension"])
                daf = np.asarray(trial["dynamic_amplification"])
                assert peak.shape == qs.shape == daf.shape == (3,)
                # ropes never push: end-of-step and sub-step peak tensions are >= 0, the peak bounds the end values
                assert min(trial["min_cable_tension"]) >= 0.0 and (peak >= 0.0).all()
                assert (peak >= np.asarray(trial["max_cable_tension"]) - 1e-9).all()
                # the quasi-static (rigid, along the reference) tension carries the load: > 0, and DAF = peak / it
                assert (qs > 0.0).all()
                np.testing.assert_allclose(daf, peak / qs)
                assert trial["max_dynamic_amplification"] == pytest.approx(daf.max())
                assert trial["max_peak_dynamic_tension"] == pytest.approx(peak.max())
                # slack and snaps: counts >= 0, durations within the trial, each one also a slack step
                assert all(isinstance(n, int) and n >= 0 for n in trial["snap_events"])
                assert trial["total_snap_events"] == sum(trial["snap_events"])
                assert all(0.0 <= d <= metrics["duration_s"] + 1e-9 for d in trial["slack_duration"])
                if trial["total_snap_events"] or max(trial["slack_duration"]) > 0:
                    assert trial["slack_events"] > 0


def test_report_fills_the_elastic_rows(quick_run):
    from baselines.reproduction.elastic_findings import COLUMNS, elastic_rows

    out, metrics = quick_run
    rows = elastic_rows(metrics)
    assert len(rows) == len(metrics["payloads_kg"]) * (metrics["trials"] + 1)
    for row in rows:
        assert len(row) == 3 + len(COLUMNS) and all(c.strip() and c not in ("n/a", "nan") for c in row), row
    text = (out / "report.md").read_text()
    section = text.split("## The elastic-cable plant")[1].split("\n## ")[0]
    table = [line for line in section.splitlines() if line.startswith("| `plant_elastic`")]
    assert len(table) == len(rows)
    for label in ("Does the ILC still learn", "How much slack", "How large the snap loads are", "Claims"):
        assert label in section, label
    assert "| cable | rigid | rigid | elastic (EA " in text
    assert 'adds `cable="elastic"`' in text


def test_exact_start_configuration_runs_through_the_controller_protocol():
    """The slack study's exact-start feedforward works where the controllers call it (act, with an index)."""
    import gymnasium as gym

    from cpmmc_gym.runner import run_trial, run_trials

    cfg = variant(CONFIGURATIONS["plant"], "exact_start", {"feedforward": EXACT_START})
    env = gym.make("CPMMC-v0", disable_env_checker=True, **cfg.env_kwargs(3000.0, 0.05))
    assert run_trial(env, cfg.pd(env), seed=0).metrics["steps"] == 5
    assert [r.metrics["steps"] for r in run_trials(env, cfg.ilc(env), 2, seed=0)] == [5, 5]
    env.close()
