"""baselines.benchmark: controller specs, the per-episode table, files, user classes by import path."""

from __future__ import annotations

import json
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401
from baselines.benchmark import (
    COLUMNS,
    format_table,
    load_class,
    main,
    make_controller,
    parse_specs,
    run_benchmark,
)

USER_MODULE = textwrap.dedent(
    '''
    import numpy as np
    from cpmmc_gym.controllers import Controller, PDController


    class HalfGainPD(Controller):
        """Built with from_env: a plant PD with half the gains."""

        def __init__(self, pd):
            self.pd = pd
            self.dof = pd.dof
            pd.kp *= 0.5
            pd.kd *= 0.5
            self.trials = []

        @classmethod
        def from_env(cls, env):
            # fixed gains (tuned for the env's load), so that halving them here sticks
            return cls(PDController.from_env(env, gain_payload_mass=env.unwrapped.model.payload_mass))

        def begin_trial(self, trial, info=None, index=0):
            self.trials.append(trial)

        def act(self, obs, info, index=0):
            return self.pd.act(obs, info)


    class GravityOnly:
        """Built as Class(env): duck-typed, gravity feedforward only."""

        def __init__(self, env):
            self.model = env.unwrapped.model
            self.dof = self.model.dof

        def begin_trial(self, trial, info=None, index=0):
            pass

        def act(self, obs, info, index=0):
            return self.model.gravity_vector(info["q_desired"])

        def end_trial(self, log, index=0):
            pass
    '''
)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_cpmmc_controllers.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_cpmmc_controllers"


def test_two_controllers_two_episodes_table_has_the_right_rows():
    rows = run_benchmark(parse_specs(["pd", "ilc"]), episodes=2)
    assert [(r["controller"], r["episode"]) for r in rows] == [("pd", 0), ("pd", 1), ("ilc", 0), ("ilc", 1)]
    assert [r["trial"] for r in rows] == [0, 1, 0, 1]
    pd0, pd1, ilc0, ilc1 = rows
    # PD does not learn: identical episodes; ILC's trial 0 is PD, then it learns
    assert pd0["max_load_error"] == pd1["max_load_error"]
    assert ilc0["max_load_error"] == pytest.approx(pd0["max_load_error"], rel=1e-9)
    assert ilc1["max_load_error"] < 0.5 * ilc0["max_load_error"]
    for r in rows:
        for key in COLUMNS:
            assert key in r
        assert r["max_load_error"] >= r["rms_load_error"] > 0
        assert r["energy"] > 0 and r["peak_power"] > 0 and r["wall_time"] > 0
    table = format_table(rows).splitlines()
    assert len(table) == 1 + 4
    assert "max e_P [m]" in table[0] and "slack" in table[0]
    assert table[1].startswith("pd") and table[3].startswith("ilc")


def test_cli_writes_csv_json_png(tmp_path, capsys):
    out = tmp_path / "bench"
    main(["base=pd", "pd-paper", "--episodes", "2", "--out", str(out)])
    printed = capsys.readouterr().out
    assert "base" in printed and "pd-paper" in printed
    lines = (tmp_path / "bench.csv").read_text().strip().splitlines()
    assert lines[0].split(",") == COLUMNS and len(lines) == 5
    data = json.loads((tmp_path / "bench.json").read_text())
    assert len(data["episodes"]) == 4 and len(data["episodes"][0]["max_joint_error"]) == 6
    assert data["meta"]["command"].startswith("python -m baselines.benchmark")
    assert (tmp_path / "bench.png").stat().st_size > 1000


def test_user_controller_by_import_path(user_module):
    rows = run_benchmark(
        parse_specs([f"half={user_module}:HalfGainPD", f"{user_module}:GravityOnly", "pd"]), episodes=1
    )
    half, grav, pd = rows
    assert half["controller"] == "half" and grav["controller"] == f"{user_module}:GravityOnly"
    assert half["max_load_error"] > pd["max_load_error"]  # weaker gains track worse
    assert np.isfinite(grav["max_load_error"])
    env = gym.make("CPMMC-v0")
    ctrl = make_controller(f"{user_module}:HalfGainPD", env)
    assert type(ctrl).__name__ == "HalfGainPD"


def test_bad_specs_fail_clearly(user_module):
    env = gym.make("CPMMC-v0")
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("nonsense", env)
    with pytest.raises(ValueError, match="cannot import module"):
        load_class("no_such_module_xyz:Foo")
    with pytest.raises(ValueError, match="has no attribute"):
        load_class(f"{user_module}:Missing")
    with pytest.raises(ValueError, match="no such policy directory"):
        make_controller("results/no_such_policy_dir", env)
    with pytest.raises(ValueError, match="no such policy directory"):
        make_controller("policy:results/no_such_policy_dir", env)
    with pytest.raises(ValueError, match="no such RobustILC memory file"):
        make_controller("ilc:no_such_memory.npz", env)
    with pytest.raises(ValueError, match="episodes"):
        run_benchmark(parse_specs(["pd"]), episodes=0)
    assert parse_specs(["pd", "pd"]) == [("pd", "pd"), ("pd#2", "pd")]


def test_episode_row_uses_the_shared_headline_numbers():
    from baselines.benchmark import episode_row
    from cpmmc_gym.controllers import PDController
    from cpmmc_gym.metrics import headline
    from cpmmc_gym.runner import run_trial

    env = gym.make("CPMMC-v0", terminate_on_slack=False)
    res = run_trial(env, PDController.from_env(env), seed=0)
    h = headline(res.metrics)
    row = episode_row("pd", 0, res)
    assert {k: row[k] for k in h} == h
    e = np.asarray(res.metrics["max_joint_error"])
    assert h["max_slewing_error"] == e[:3].max() and h["max_cable_error"] == e[3:6].max()
    assert h["peak_power"] == max(res.metrics["max_power"]) and "max_cylinder_error" not in h


def test_elastic_plant_rows_carry_slack_and_snap_loads(tmp_path):
    """The benchmark on the elastic plant writes its rope metrics (issue 10, item 3)."""
    from baselines.benchmark import write_results

    rows = run_benchmark(parse_specs(["pd"]), episodes=1, env_kwargs={"cable": "elastic", "duration": 0.5})
    (row,) = rows
    assert row["snap_events"] >= 0 and row["slack_duration"] >= 0.0
    assert row["peak_dynamic_tension"] >= row["max_cable_tension"] > 0.0
    csv_path, _ = write_results(rows, tmp_path / "elastic")
    header = csv_path.read_text().splitlines()[0].split(",")
    assert {"slack_duration", "snap_events", "peak_dynamic_tension", "dynamic_amplification"} <= set(header)


def test_suite_flag_runs_every_task_and_trial(tmp_path, capsys):
    from cpmmc_gym.tasks import load_suite

    v = load_suite("validation")
    suite = tmp_path / "two.json"
    suite.write_text(json.dumps([v.tasks[30].to_dict(), v.tasks[34].to_dict()]))
    out = tmp_path / "bench"
    rows = main(["pd", "ilc", "--suite", str(suite), "--episodes", "2", "--out", str(out), "--no-plot"])
    assert [(r["controller"], r["task_index"], r["trial"]) for r in rows] == [
        (c, t, k) for c in ("pd", "ilc") for t in (0, 1) for k in (0, 1)]
    ilc = {(r["task_index"], r["trial"]): r["max_load_error"] for r in rows if r["controller"] == "ilc"}
    assert ilc[0, 1] < 0.5 * ilc[0, 0] and ilc[1, 1] < 0.5 * ilc[1, 0]  # re-learns each task
    assert rows[0]["payload_mass"] == v.tasks[30].payload_mass  # the task's load, not --mass
    printed = capsys.readouterr().out
    assert "task" in printed.splitlines()[0] and len(printed.strip().splitlines()) >= 1 + 8
    lines = (tmp_path / "bench.csv").read_text().strip().splitlines()
    assert lines[0].startswith("controller,task_index,trial") and len(lines) == 9
    assert json.loads((tmp_path / "bench.json").read_text())["meta"]["suite"] == "two"


def test_widened_distribution_check_runs_and_rejects_a_bad_task_count(capsys):
    from baselines.widened import WIDENED_RANGES, main, widened_distribution, widened_tasks
    from cpmmc_gym.tasks import TaskDistribution

    train = TaskDistribution()
    for name, (lo, hi) in WIDENED_RANGES.items():  # every range reaches beyond the training one
        t_lo, t_hi = getattr(train, name)
        assert hi > t_hi, name
        assert lo < t_lo or name in ("duration", "amplitude_scale", "slewing_lag", "winch_lag"), name
    assert widened_distribution().duration == WIDENED_RANGES["duration"]
    tasks = widened_tasks(2, seed=5)
    assert all(6.0 <= t.duration <= 8.0 for t in tasks)
    table = main(["pd", "ct", "--tasks", "2", "--seed", "5"])
    assert [t["controller"] for t in table] == ["pd", "ct"] and table[0]["median_error_ratio"] == 1.0
    assert table[1]["tasks"] == 2
    with pytest.raises(SystemExit):
        main(["pd", "--tasks", "0"])
    assert "--tasks" in capsys.readouterr().err
