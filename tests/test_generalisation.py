"""baselines.generalisation: target ratios on synthetic per-task arrays, the CLI end to end on a 2-task suite,
and ``--suite`` validation in the generalisation, benchmark and evaluate CLIs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baselines.generalisation import FEW_SEEDS, markdown, parse_policies, summarise, target_ratios

# ------------------------------------------------------------ ratio logic (no simulation)
PD = np.array([1.0, 2.0, 4.0])
CT = np.array([0.5, 1.0, 2.0])
ILC1 = np.array([0.1, 0.2, 0.4])


def _ratios(factor, seeds=5, **kw):
    err = np.tile(factor * PD, (seeds, 1))
    return target_ratios(err, PD, CT, ILC1, force=np.tile(PD, (seeds, 1)), pd_force=PD,
                         slack=np.zeros((seeds, 3)), pd_slack=np.zeros(3), reps=100, **kw)


def test_ratios_are_medians_over_tasks_of_per_task_ratios():
    err = np.array([[0.1, 1.0, 0.4]] * 5)  # per-task ratios to PD: 0.1, 0.5, 0.1
    t = target_ratios(err, PD, CT, ILC1, force=np.array([[2.0, 2.0, 2.0]] * 5), pd_force=PD,
                      slack=np.array([[0, 3, 0]] * 5), pd_slack=np.array([0, 0, 7]), reps=100)
    assert t["vs_pd_median"]["per_seed"] == pytest.approx([0.1] * 5)
    assert t["vs_pd_max"]["per_seed"] == pytest.approx([0.5] * 5)
    assert t["vs_ct"]["per_seed"] == pytest.approx([0.2] * 5)  # 0.2, 1.0, 0.2
    assert t["vs_ilc1"]["per_seed"] == pytest.approx([1.0] * 5)  # 1, 5, 1
    assert t["force_vs_pd"]["per_seed"] == pytest.approx([1.0] * 5)  # 2, 1, 0.5
    assert t["new_slack"]["per_seed"] == [3.0] * 5  # slack on task 1, where PD has none
    assert t["vs_pd_median"]["pass"] and t["vs_pd_max"]["pass"] and t["vs_ct"]["pass"] and t["force_vs_pd"]["pass"]
    assert t["vs_ilc1"]["pass"] is False  # strictly below 1
    assert t["new_slack"]["pass"] is False
    assert t["vs_pd_median"]["iqm"] == pytest.approx(0.1)


@pytest.mark.parametrize("key, below, above", [
    ("vs_pd_median", 0.19, 0.21), ("vs_pd_max", 0.49, 0.51), ("vs_ct", 0.24, 0.26), ("vs_ilc1", 0.09, 0.1),
])
def test_pass_flips_at_the_threshold(key, below, above):
    assert _ratios(below)[key]["pass"] is True
    assert _ratios(above)[key]["pass"] is False
    assert _ratios(below)[key]["seeds_passing"] == 5


def test_iqm_over_seeds_trims_an_outlier_seed():
    err = np.tile(0.1 * PD, (5, 1))
    err[0] *= 10  # one bad seed: its per-seed ratio is 1.0
    t = target_ratios(err, PD, reps=100)
    assert t["vs_pd_median"]["per_seed"][0] == pytest.approx(1.0)
    assert t["vs_pd_median"]["iqm"] < 0.2 and t["vs_pd_median"]["pass"]
    assert t["vs_pd_median"]["seeds_passing"] == 4
    assert "vs_ct" not in t and "new_slack" not in t  # baselines not given: targets skipped


def test_fewer_than_5_seeds_gives_per_seed_values_only():
    t = _ratios(0.1, seeds=3)
    for entry in t.values():
        assert entry["iqm"] is None and entry["pass"] is None and entry["note"] == FEW_SEEDS
        assert len(entry["per_seed"]) == 3


def test_parse_policies():
    assert parse_policies(["A=x,y", "z", "A=w"]) == {"A": ["x", "y", "w"], "z": ["z"]}
    with pytest.raises(ValueError, match="LABEL=DIR"):
        parse_policies(["A="])


# ------------------------------------------------------------ the CLI end to end
@pytest.fixture(scope="module")
def two_tasks(tmp_path_factory):
    """A suite file of the two shortest validation tasks (3.0 s and 3.1 s)."""
    from cpmmc_gym.tasks import load_suite

    v = load_suite("validation")
    path = tmp_path_factory.mktemp("suite") / "two.json"
    path.write_text(json.dumps([v.tasks[30].to_dict(), v.tasks[34].to_dict()]))
    return path


@pytest.fixture(scope="module")
def tiny_policies(tmp_path_factory):
    """Five untrained PPO residuals over PD (seeds 0-4): near-zero residuals, so close to PD."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3 import PPO

    from training.common import save_policy

    class Spaces(gym.Env):
        def __init__(self):
            self.observation_space = gym.make("CPMMC-v0").observation_space
            self.action_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)

    root = tmp_path_factory.mktemp("policies")
    dirs = []
    for s in range(5):
        model = PPO("MlpPolicy", Spaces(), seed=s, policy_kwargs={"net_arch": [8]}, device="cpu")
        dirs.append(str(save_policy(root / f"s{s}", model, {"algorithm": "ppo", "base": "pd", "scale": "plant",
                                                             "obs_scaler": None, "seed": s})))
    return dirs


def test_cli_end_to_end_on_a_two_task_suite(two_tasks, tiny_policies, tmp_path, capsys):
    from baselines.generalisation import main

    out = tmp_path / "gen"
    doc = main(["--suite", str(two_tasks), "--policies", "tiny=" + ",".join(tiny_policies), "--ilc-trials", "1", "--out", str(out), "--reps", "100"])
    printed = capsys.readouterr().out
    assert "ILC trial 1" in printed and "pass" in printed and "FAIL" in printed
    names = ("two_per_task.csv", "two_summary.json", "two_summary.md", "two_scatter_tiny.png", "two_intervals.png")
    for name in names:
        assert (out / name).exists(), name
    lines = (out / "two_per_task.csv").read_text().strip().splitlines()
    assert len(lines) == 1 + 2 * (2 + 1 + 5)  # PD, CT, ILC trial 1, 5 policy seeds; 2 tasks each
    summary = json.loads((out / "two_summary.json").read_text())
    meta = summary["meta"]
    assert meta["suite"] == "two" and meta["n_tasks"] == 2 and meta["policies"]["tiny"] == tiny_policies
    assert meta["policy_seeds"]["tiny"] == [0, 1, 2, 3, 4]
    assert meta["command"].startswith("python -m baselines.generalisation") and "git_commit" in meta
    c = summary["controllers"]
    assert set(c) == {"PD", "CT", "ILC trial 1"}
    assert c["ILC trial 1"]["median_max_load_error"] < 0.5 * c["PD"]["median_max_load_error"]
    tiny = summary["policies"]["tiny"]
    lo, hi = tiny["ci_max_load_error"]
    assert lo <= tiny["iqm_max_load_error"] <= hi
    # an untrained residual is about PD: fails the PD and ILC targets, adds no slack
    t = tiny["targets"]
    assert t["vs_pd_median"]["pass"] is False and t["vs_ilc1"]["pass"] is False
    assert 0.8 < t["vs_pd_median"]["iqm"] < 1.2
    assert doc["policies"]["tiny"]["n_seeds"] == 5
    # the same rows summarised with only 2 of the seeds: per-seed values, no IQM, no pass/fail
    rows = [{**r, "controller": "few"} if r["controller"] == "tiny" else r for r in doc["rows"]]
    few = summarise(rows, {"few": tiny_policies[:2]}, [1], reps=100)["policies"]["few"]
    assert few["iqm_max_load_error"] is None and few["note"] == FEW_SEEDS
    assert few["per_seed_median_max_load_error"] == tiny["per_seed_median_max_load_error"][:2]
    assert all(t["pass"] is None for t in few["targets"].values())
    assert FEW_SEEDS in markdown({"controllers": {}, "policies": {"few": few}})


def test_quick_uses_the_first_tasks(two_tasks, tmp_path):
    from baselines.generalisation import main

    doc = main(["--suite", str(two_tasks), "--quick", "1", "--ilc-trials", "--out", str(tmp_path), "--no-plot"])
    assert doc["meta"]["n_tasks"] == 1 and set(doc["controllers"]) == {"PD", "CT"}
    assert {r["task_index"] for r in doc["rows"]} == {0}


# ------------------------------------------------------------ --suite validation in the three CLIs
def _clis():
    from baselines.benchmark import main as bench
    from baselines.generalisation import main as gen

    clis = [("generalisation", gen, []), ("benchmark", bench, ["pd"])]
    try:
        from training.evaluate import main as ev

        clis.append(("evaluate", ev, []))
    except ImportError:  # pragma: no cover - without the rl extra
        pass
    return clis


@pytest.mark.parametrize("suite, message", [("nope", "validation"), ("train", "train is a distribution")])
def test_suite_flag_rejects_unknown_names_and_train(suite, message, capsys):
    for name, cli, extra in _clis():
        with pytest.raises(SystemExit) as exc:
            cli(extra + ["--suite", suite])
        assert exc.value.code == 2, name
        err = capsys.readouterr().err
        assert "--suite" in err and message in err, (name, err)
        if suite == "nope":
            assert "'test'" in err and "'paper'" in err, name
