"""Training on tasks (issue 9): the CLI's task flags, selection on a held-out suite, what policy.json records."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv  # noqa: E402
from cpmmc_gym.suite_eval import run_suite  # noqa: E402
from cpmmc_gym.tasks import load_suite  # noqa: E402
from training import load_controller  # noqa: E402
from training.train_residual import main, parse_args  # noqa: E402


@pytest.mark.parametrize("argv, message", [
    (["--tasks", "validation"], "held out"),
    (["--tasks", "test"], "held out"),
    (["--tasks", "nope"], "known suites"),
    (["--tasks", "train", "--duration", "5"], "--duration: defines one task"),
    (["--tasks", "train", "--mass-range", "2000", "3000"], "--mass-range"),
    (["--select-on", "test"], "never seen"),
    (["--select-on", "train"], "--select-on"),
    (["--path", "no_such_file.json"], "--path"),
    (["--disturbance-noise", "1"], "--disturbance-noise"),
    (["--preview", "-1"], "--preview"),
])
def test_task_flags_reject_bad_input_naming_the_flag(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_path_file_with_a_point_outside_the_workspace_names_the_point(tmp_path, capsys):
    f = tmp_path / "path.json"
    f.write_text(json.dumps({"times": [0.0, 2.0, 4.0], "points": [[10.0, 5.77, 5.0], [10.0, 5.77, 6.0],
                                                                   [30.0, 5.77, 6.0]]}))
    with pytest.raises(SystemExit):
        parse_args(["--path", str(f)])
    err = capsys.readouterr().err
    assert "--path" in err and "point 2" in err


def test_training_on_the_distribution_selects_on_a_held_out_suite_and_records_it(tmp_path):
    suite_file = tmp_path / "select.json"
    tasks = load_suite("validation").tasks[:2]
    suite_file.write_text(json.dumps([t.to_dict() for t in tasks]))
    out = tmp_path / "run"
    result = main(["--algo", "ppo", "--base", "ct", "--tasks", "train", "--n-envs", "2", "--total-steps", "800",
                   "--n-steps", "200", "--batch-size", "200", "--n-epochs", "1", "--eval-freq", "400",
                   "--checkpoint-freq", "800", "--select-on", str(suite_file), "--out", str(out),
                   "--no-tensorboard", "--no-progress", "--verbose", "0"])
    cfg = json.loads((out / "best" / "policy.json").read_text())
    assert cfg["tasks"]["suite"] == "train" and "distribution" in cfg["tasks"]
    assert cfg["env_kwargs"]["reference_preview"] == [0, 10, 25]
    assert cfg["select_on"] == str(suite_file)
    assert cfg["git_commit"]
    rows = [r for r in result["final_evaluation"]]
    assert sorted(r["task_index"] for r in rows) == [0, 1]
    # the documented loader gives a controller for an env with the policy's observation, and says what is wrong
    env = CPMMCEnv(task=tasks[0], reference_preview=(0, 10, 25))
    ctrl = load_controller(out / "best", env)
    obs, info = env.reset(seed=0)
    ctrl.begin_trial(0, info, 0)
    assert np.isfinite(ctrl.act(obs, info, 0)).all()
    with pytest.raises(ValueError, match="reference_preview"):
        load_controller(out / "best", CPMMCEnv())
    # run_suite builds the env from policy.json by itself
    rows = run_suite(f"policy:{out / 'best'}", tasks, name="p")
    assert len(rows) == 2 and all(np.isfinite(r["max_load_error"]) for r in rows)


def test_one_task_from_the_flags_is_the_task_trained_and_selected_on(tmp_path):
    out = tmp_path / "run"
    main(["--algo", "ppo", "--base", "pd", "--duration", "2", "--disturbance-scale", "3", "--mass", "5000",
          "--n-envs", "2", "--total-steps", "400", "--n-steps", "200", "--batch-size", "200", "--n-epochs", "1",
          "--eval-freq", "400", "--checkpoint-freq", "400", "--out", str(out), "--no-tensorboard",
          "--no-progress", "--verbose", "0"])
    cfg = json.loads((out / "final" / "policy.json").read_text())
    task = cfg["tasks"]["task"]
    assert task["duration"] == 2.0 and task["payload_mass"] == 5000.0
    assert task["disturbance"]["amplitude_scale"] == 3.0
    assert cfg["select_on"] == "the training task"
    venv = CPMMCVectorEnv(num_envs=1, task=load_suite("paper").tasks[0], reference_preview=(0, 10, 25))
    assert load_controller(out / "final", venv) is not None
