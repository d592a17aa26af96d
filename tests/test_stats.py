"""training.stats: rliable's IQM and stratified bootstrap CIs over seeds, the tables and plots."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from training import stats

FIELDS = ["timesteps", "wall_time", "payload_mass", "max_load_error", "slack_steps", "total_reward", "score"]


def make_run(root, name, seed, errors_by_step, label=None, best_timesteps=None):
    """A fake run directory: ``errors_by_step[t][mass]`` is the max load error at evaluation ``t``."""
    d = root / name
    d.mkdir(parents=True)
    with open(d / "evaluations.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for t, per_mass in errors_by_step.items():
            for m, e in per_mass.items():
                w.writerow({"timesteps": t, "wall_time": 1.0, "payload_mass": m, "max_load_error": e,
                            "slack_steps": 0, "total_reward": -e, "score": e})
    last = max(errors_by_step)
    (d / "summary.json").write_text(json.dumps({"algorithm": "ppo", "base": "pd", "seed": seed,
                                                "best_timesteps": best_timesteps or last}))
    if label is not None:
        (d / "sweep_trial.json").write_text(json.dumps({"configuration": label, "seed": seed}))
    return d


def test_iqm_of_one_to_eight_is_the_mean_of_the_middle_half_and_inside_its_ci():
    scores = {"a": np.arange(1.0, 9.0)[:, None]}  # 8 runs, 1 task
    est = stats.iqm_interval_estimates(scores, reps=2000)["a"]
    assert est.iqm == pytest.approx(np.mean([3, 4, 5, 6]))  # 4.5
    assert est.ci_low < est.iqm < est.ci_high
    assert 1.0 <= est.ci_low and est.ci_high <= 8.0
    assert (est.n_runs, est.n_tasks, est.few_seeds) == (8, 1, False)


def test_iqm_pools_runs_and_tasks_and_ignores_outliers():
    # 5 runs x 4 tasks = 20 scores; the trimmed mean drops the 5 lowest and 5 highest.
    values = np.arange(20.0)
    values[-1] = 1e6  # an outlier seed-task pair does not move the IQM
    est = stats.iqm_interval_estimates({"a": values.reshape(5, 4)}, reps=1000)["a"]
    assert est.iqm == pytest.approx(np.mean(np.arange(5.0, 15.0)))
    assert est.ci_high < 100


def test_bootstrap_is_seeded_and_leaves_the_global_state_alone():
    rng = np.random.default_rng(1)
    scores = {"a": rng.normal(size=(6, 3))}
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    e1 = stats.iqm_interval_estimates(scores, reps=500, seed=7)["a"]
    e2 = stats.iqm_interval_estimates(scores, reps=500, seed=7)["a"]
    e3 = stats.iqm_interval_estimates(scores, reps=500, seed=8)["a"]
    assert (e1.ci_low, e1.ci_high) == (e2.ci_low, e2.ci_high)
    assert (e1.ci_low, e1.ci_high) != (e3.ci_low, e3.ci_high)
    assert np.array_equal(np.random.get_state()[1], before)


def test_wider_confidence_gives_a_wider_interval():
    scores = {"a": np.random.default_rng(0).normal(size=(10, 2))}
    e90 = stats.iqm_interval_estimates(scores, reps=2000, confidence=0.9)["a"]
    e99 = stats.iqm_interval_estimates(scores, reps=2000, confidence=0.99)["a"]
    assert e99.ci_low < e90.ci_low and e99.ci_high > e90.ci_high


def test_rank_follows_the_metric_direction():
    scores = {"worse": np.full((5, 1), 0.4) + np.arange(5)[:, None] * 1e-3,
              "better": np.full((5, 1), 0.01) + np.arange(5)[:, None] * 1e-3}
    err = stats.iqm_interval_estimates(scores, "max_load_error", reps=200)
    assert (err["better"].rank, err["worse"].rank) == (1, 2)
    assert err["better"].lower_is_better
    rew = stats.iqm_interval_estimates(scores, "total_reward", reps=200)
    assert (rew["worse"].rank, rew["better"].rank) == (1, 2)  # higher reward wins
    assert not rew["worse"].lower_is_better


def test_fewer_than_five_seeds_is_refused_with_the_reason_unless_allowed():
    scores = {"a": np.arange(4.0)[:, None]}
    with pytest.raises(stats.FewSeedsError, match=r">= 5 seeds.*'a': 4.*--allow-few-seeds"):
        stats.iqm_interval_estimates(scores, reps=100)
    est = stats.iqm_interval_estimates(scores, reps=100, allow_few_seeds=True)["a"]
    assert est.few_seeds


@pytest.mark.parametrize("kwargs, match", [
    ({"metric": "accuracy"}, "metric: unknown 'accuracy'"),
    ({"reps": 0}, "reps: must be >= 1"),
    ({"confidence": 1.5}, r"confidence: must be in \(0, 1\)"),
    ({"min_runs": -1}, "min_runs: must be >= 1"),
])
def test_bad_arguments_name_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stats.iqm_interval_estimates({"a": np.ones((5, 1))}, **kwargs)


def test_bad_scores_are_refused():
    with pytest.raises(ValueError, match=r"shape \(runs, tasks\)"):
        stats.iqm_interval_estimates({"a": np.ones(5)})
    with pytest.raises(ValueError, match="non-finite"):
        stats.iqm_interval_estimates({"a": np.array([[1.0], [np.nan], [1], [1], [1]])})


@pytest.fixture
def sweep_dir(tmp_path):
    """Two configurations x 5 seeds x 2 tasks (3 t, 10 t), evaluated at 100 and 200 steps."""
    root = tmp_path / "sweep"
    for s in range(5):
        make_run(root, f"good/s{s}", s, {100: {3000.0: 0.30 + s / 100, 10000.0: 0.35},
                                         200: {3000.0: 0.02 + s / 1000, 10000.0: 0.03 + s / 1000}}, label="good")
        make_run(root, f"bad/s{s}", s, {100: {3000.0: 0.5, 10000.0: 0.6},
                                        200: {3000.0: 0.40 + s / 100, 10000.0: 0.45}}, label="bad")
    return root


def test_summarise_a_sweep_writes_the_table_curves_and_plots(sweep_dir, tmp_path):
    out = tmp_path / "out"
    baseline = {3000.0: 0.42, 10000.0: 0.40}
    groups = stats.group_runs(stats.find_runs(sweep_dir))
    assert sorted(groups) == ["bad", "good"] and [r.seed for r in groups["good"]] == [0, 1, 2, 3, 4]
    doc = stats.summarise(groups, out, reps=500, curve_reps=200, baseline=baseline, baseline_name="PD")
    first = doc["estimates"][0]
    assert first["label"] == "good" and first["rank"] == 1
    good = stats.final_scores(groups["good"])[0]
    assert good.shape == (5, 2)
    assert first["iqm"] == pytest.approx(stats._require_rliable()[1].aggregate_iqm(good))
    assert first["ci_low"] <= first["iqm"] <= first["ci_high"]
    with open(out / "iqm.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["label"] for r in rows] == ["good", "bad"]
    curves = {r["timesteps"] for r in csv.DictReader(open(out / "curves.csv")) if r["configuration"] == "good"}
    assert curves == {"100", "200"}
    assert doc["curves"]["good"]["iqm"][0] > doc["curves"]["good"]["iqm"][1]  # it learned
    per_task = {r["task"]: r for r in doc["per_task"]["good"]}
    assert per_task[3000.0]["baseline"] == 0.42 and per_task[3000.0]["ratio"] < 0.1
    for png in ("iqm.png", "curves.png", "per_task.png"):
        assert (out / png).stat().st_size > 1000


def test_cli_labels_globs_and_refuses_few_seeds(sweep_dir, tmp_path, capsys):
    out = tmp_path / "cli"
    with pytest.raises(SystemExit) as exc:
        stats.main([f"A={sweep_dir / 'good' / 's0'}", f"A2={sweep_dir / 'good' / 's1'}", "--out", str(out)])
    assert exc.value.code == 2
    assert ">= 5 seeds" in capsys.readouterr().err
    doc = stats.main([f"A={sweep_dir / 'good'}", "--reps", "200", "--curve-reps", "50", "--out", str(out),
                      "--no-plots", "--checkpoint", "best"])
    assert [e["label"] for e in doc["estimates"]] == ["A"]
    assert "| 1 | A |" in capsys.readouterr().out
    assert not (out / "iqm.png").exists()


def test_baseline_csv_of_training_evaluate(tmp_path, sweep_dir):
    path = tmp_path / "eval.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["controller", "payload_mass", "max_load_error"])
        w.writeheader()
        w.writerows([{"controller": "PD", "payload_mass": 3000.0, "max_load_error": 0.42},
                     {"controller": "PD", "payload_mass": 10000.0, "max_load_error": 0.41},
                     {"controller": "ILC", "payload_mass": 3000.0, "max_load_error": 0.01}])
    assert stats.load_baseline(path, "PD") == {3000.0: 0.42, 10000.0: 0.41}
    with pytest.raises(ValueError, match="several controllers"):
        stats.load_baseline(path, None)
    with pytest.raises(ValueError, match="no controller 'LQR'.*known"):
        stats.load_baseline(path, "LQR")
    groups = stats.group_runs(stats.find_runs(sweep_dir / "good"))
    with pytest.raises(ValueError, match=r"baseline: no value for task\(s\) \[10000.0\]"):
        stats.summarise(groups, tmp_path / "o", reps=50, curve_reps=10, baseline=stats.load_baseline(path, "ILC"),
                        plots=False)


def test_bad_run_directories_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no summary.json below"):
        stats.find_runs(tmp_path)
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "summary.json").write_text("{}")
    with pytest.raises(FileNotFoundError, match="has no evaluations.csv"):
        stats.find_runs(tmp_path / "r")
    make_run(tmp_path, "x/a", 0, {10: {3000.0: 0.1}}, label="c")
    make_run(tmp_path, "x/b", 0, {10: {3000.0: 0.2}}, label="c")
    with pytest.raises(ValueError, match=r"'c': seed\(s\) \[0\] appear in several runs"):
        stats.group_runs(stats.find_runs(tmp_path / "x"))
    make_run(tmp_path, "y/a", 0, {10: {3000.0: 0.1}}, label="d")
    make_run(tmp_path, "y/b", 1, {10: {5000.0: 0.2}}, label="d")
    with pytest.raises(ValueError, match=r"lacks task\(s\)"):
        stats.final_scores(stats.group_runs(stats.find_runs(tmp_path / "y"))["d"])
