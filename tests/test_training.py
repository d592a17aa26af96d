"""Training package: the SB3 adapter over the native vector env, a tiny training run, saving/loading, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import cpmmc_gym  # noqa: E402,F401
from cpmmc_gym.controllers import PDController, make_controller  # noqa: E402
from cpmmc_gym.controllers.residual import plant_residual_scale, residual_scale  # noqa: E402
from cpmmc_gym.runner import run_trial, run_vector_trials  # noqa: E402
from cpmmc_gym.wrappers import ObservationScaler  # noqa: E402
from training import load_controller  # noqa: E402
from training.common import load_policy, make_train_env, training_obs_scaler  # noqa: E402
from training.vec_env import ResidualVecEnv, monitored, shaping_penalty  # noqa: E402


def test_import_cpmmc_gym_does_not_import_torch_or_sb3():
    code = (
        "import sys, cpmmc_gym, cpmmc_gym.wrappers, cpmmc_gym.controllers, gymnasium as gym;"
        "gym.make('CPMMC-v0');"
        "bad = [m for m in ('torch', 'stable_baselines3', 'training') if m in sys.modules];"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_one_pd_on_a_vector_env_equals_single_env_pd_for_each_load():
    masses = [3000.0, 4321.0, 10000.0]
    venv = gym.make_vec("CPMMC-v0", num_envs=3, vectorization_mode="vector_entry_point", payload_masses=masses,
                        terminate_on_slack=False)
    results = run_vector_trials(venv, make_controller("pd", venv), 1, seed=0)
    for m, (res,) in zip(masses, results):
        env = gym.make("CPMMC-v0", payload_mass=m, terminate_on_slack=False)
        single = run_trial(env, PDController.from_env(env), seed=0)
        np.testing.assert_allclose(res.log["q"], single.log["q"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.log["tau"], single.log["tau"], rtol=1e-12, atol=1e-9)


def test_native_adapter_with_zero_action_reproduces_single_env_pd_and_autoresets_same_step():
    venv = monitored(ResidualVecEnv(2, base="pd", scale="plant", obs_scaler=None, seed=0, terminate_on_slack=False,
                                    payload_mass=5000.0))
    obs = venv.reset()
    env = gym.make("CPMMC-v0", payload_mass=5000.0, terminate_on_slack=False)
    pd = PDController.from_env(env)
    o, info = env.reset(seed=0)
    pd.begin_trial(0, info)
    np.testing.assert_allclose(obs[0], o, atol=1e-9)
    errors = []
    for k in range(400):
        obs, rew, done, infos = venv.step(np.zeros((2, 6), dtype=np.float32))
        o, r, term, trunc, info = env.step(pd.act(o, info))
        errors.append(info["load_error"])
        if k < 399:
            np.testing.assert_allclose(obs[0], o, rtol=1e-6, atol=1e-6)
            assert not done.any()
        np.testing.assert_allclose(rew[0], r, rtol=1e-5)
    assert trunc and done.all()
    np.testing.assert_allclose(infos[0]["terminal_observation"], o, rtol=1e-6, atol=1e-6)
    assert infos[0]["TimeLimit.truncated"] is True
    ep = infos[0]["episode"]  # SB3's VecMonitor, with the episode's max load error and slack steps
    assert ep["l"] == 400 and ep["slack_steps"] == 0
    assert ep["max_load_error"] == pytest.approx(max(errors), rel=1e-6)
    # same-step autoreset: the returned observation is already the next trial's first one
    o0, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[0], o0, atol=1e-9)


def test_native_adapter_terminates_on_slack_and_scales_by_mass():
    venv = ResidualVecEnv(2, base="none", scale="plant", seed=1, payload_mass_range=(3000.0, 10000.0))
    venv.reset()
    m = venv.payload_masses
    assert np.all((m >= 3000.0) & (m <= 10000.0)) and m[0] != m[1]
    np.testing.assert_allclose(venv.scale, plant_residual_scale(dof=6, payload_mass=m))
    # without a base and with zero residual, nothing holds the load up: slack at once
    _, _, done, infos = venv.step(np.zeros((2, 6), np.float32))
    assert done.all()
    assert all(i["termination_reason"] == "cable_slack" for i in infos)
    assert all("terminal_observation" in i for i in infos)
    np.testing.assert_allclose([i["payload_mass"] for i in infos], m)
    m2 = venv.payload_masses  # redrawn at the same-step reset
    assert not np.allclose(m2, m)
    np.testing.assert_allclose(venv.scale, plant_residual_scale(dof=6, payload_mass=m2))
    pen = shaping_penalty(np.array([1.0, 0.0]), np.array([-5.0, 1e9]), np.array([3000.0, 3000.0]), 2.0, 0.5, 0.1)
    np.testing.assert_allclose(pen, [2.5, 0.0])


def test_train_env_has_unit_action_space():
    venv = make_train_env(n_envs=2, payload_mass_range=(3000.0, 7000.0), seed=0)
    assert venv.action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    obs = venv.reset()
    assert obs.shape == (2, 31) and obs.dtype == np.float32
    obs, rew, done, infos = venv.step(np.zeros((2, 6), np.float32))
    assert np.isfinite(rew).all()
    venv.close()


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from training.train_residual import main

    out = tmp_path_factory.mktemp("run") / "sac"
    result = main(["--algo", "sac", "--total-steps", "300", "--n-envs", "2", "--learning-starts", "100",
                   "--batch-size", "32", "--net-arch", "16", "16", "--eval-freq", "200", "--checkpoint-freq", "200",
                   "--mass-range", "3000", "7000", "--out", str(out), "--no-progress", "--verbose", "0"])
    return out, result


def test_tiny_training_run_saves_a_model_that_loads_and_predicts(tiny_run):
    out, result = tiny_run
    for f in ("final/model.zip", "final/policy.json", "best/model.zip", "evaluations.csv", "summary.json",
              "progress.csv"):
        assert (out / f).exists(), f
    assert result["timesteps"] >= 300
    assert result["train_time_s"] > 0
    assert list((out / "checkpoints").glob("*.zip"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["command"].startswith("python -m training.train_residual")
    model, cfg = load_policy(out / "final")
    assert cfg["algorithm"] == "sac" and cfg["base"] == "pd"
    assert cfg["git_commit"] is None or len(cfg["git_commit"]) >= 40
    env = gym.make("CPMMC-v0")
    obs, _ = env.reset(seed=0)
    x = ObservationScaler.from_dict(cfg["obs_scaler"])(obs)
    a, _ = model.predict(x, deterministic=True)
    assert a.shape == (6,) and np.all(np.abs(a) <= 1.0)


def test_loaded_policy_runs_single_and_vector_alike_and_deterministically(tiny_run):
    out, _ = tiny_run
    env = gym.make("CPMMC-v0", payload_mass=7000.0, terminate_on_slack=False)
    first = run_trial(env, load_controller(out / "best", env), seed=0)
    again = run_trial(env, load_controller(out / "best", env), seed=0)
    assert first.metrics == again.metrics
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        payload_masses=[7000.0, 3000.0], terminate_on_slack=False)
    (vec, ), _ = run_vector_trials(venv, load_controller(out / "best", venv), 1, seed=0)
    np.testing.assert_allclose(vec.log["tau"], first.log["tau"], rtol=1e-5, atol=1e-3)  # float32 policy inputs


def test_ppo_tiny_run(tmp_path):
    from training.train_residual import main

    result = main(["--algo", "ppo", "--total-steps", "128", "--n-envs", "2", "--n-steps", "32", "--batch-size", "32",
                   "--n-epochs", "1", "--net-arch", "16", "--eval-freq", "1000000", "--out", str(tmp_path / "ppo"),
                   "--no-progress", "--no-tensorboard", "--verbose", "0"])
    assert result["timesteps"] >= 128
    model, cfg = load_policy(tmp_path / "ppo" / "final")
    assert cfg["algorithm"] == "ppo"


def test_ilc_base_from_a_saved_memory(tmp_path):
    from cpmmc_gym.controllers import RobustILC
    from cpmmc_gym.runner import run_trials
    from training.train_residual import main

    env = gym.make("CPMMC-v0", terminate_on_slack=False)
    ilc = RobustILC.from_env(env)
    run_trials(env, ilc, 2, seed=0)
    mem = tmp_path / "ilc.npz"
    ilc.save(mem)
    result = main(["--algo", "sac", "--base", "ilc", "--ilc-memory", str(mem), "--total-steps", "120", "--n-envs",
                   "2", "--learning-starts", "60", "--batch-size", "16", "--net-arch", "8", "--eval-freq", "100000",
                   "--out", str(tmp_path / "run"), "--no-progress", "--no-tensorboard", "--verbose", "0"])
    assert result["base"] == f"ilc:{mem}"
    # the frozen ILC under a saved policy replays its memory
    env2 = gym.make("CPMMC-v0", terminate_on_slack=False)
    ctrl = load_controller(tmp_path / "run" / "final", env2)
    assert type(ctrl.base).__name__ == "RobustILC" and ctrl.base.frozen


def test_native_adapter_resolves_scale_like_the_wrapper():
    venv = ResidualVecEnv(2, base="none", scale={"kind": "plant", "slewing": 2000.0}, seed=0, payload_mass=5000.0)
    venv.reset()
    np.testing.assert_allclose(venv.scale[0], residual_scale({"kind": "plant", "slewing": 2000.0},
                                                             gym.make("CPMMC-v0", payload_mass=5000.0).unwrapped.model))
    for bad in ({"kind": "plant", "bogus": 1.0}, "huge", [np.inf] * 6, -1.0):
        with pytest.raises(ValueError):
            ResidualVecEnv(1, base="none", scale=bad)


def test_training_obs_scaler_is_the_one_the_agent_sees():
    venv = make_train_env(n_envs=2, payload_mass=3000.0, seed=0)
    raw = gym.make("CPMMC-v0", **{"terminate_on_slack": True, "max_load_error": 1.0})
    o, _ = raw.reset(seed=0)
    scaler = training_obs_scaler(venv)
    np.testing.assert_allclose(venv.reset()[0], scaler(o), atol=1e-6)
    venv.close()


def test_saved_policy_stores_the_training_scaler(tiny_run):
    out, result = tiny_run
    _, cfg = load_policy(out / "final")
    env = make_train_env(n_envs=1, payload_mass=3000.0)
    assert cfg["obs_scaler"] == training_obs_scaler(env).to_dict()


def test_truncated_policy_json_names_the_file(tiny_run, tmp_path):
    out, _ = tiny_run
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.zip").write_bytes((out / "final" / "model.zip").read_bytes())
    (bad / "policy.json").write_text((out / "final" / "policy.json").read_text()[:40])
    with pytest.raises(ValueError, match=r"policy\.json.*(truncated|corrupt)"):
        load_policy(bad)
    with pytest.raises(FileNotFoundError, match="no such policy directory"):
        load_policy(tmp_path / "missing")


@pytest.mark.parametrize("argv, flag", [
    (["--total-steps", "-5"], "--total-steps"),
    (["--time-limit", "-1"], "--time-limit"),
    (["--eval-freq", "0"], "--eval-freq"),
    (["--checkpoint-freq", "0"], "--checkpoint-freq"),
    (["--net-arch", "0"], "--net-arch"),
    (["--batch-size", "0"], "--batch-size"),
    (["--torch-threads", "0"], "--torch-threads"),
    (["--tension-margin", "0"], "--tension-margin"),
    (["--ilc-memory", "x.npz"], "--ilc-memory"),
    (["--base", "pd", "--ilc-memory", "x.npz"], "--ilc-memory"),
    (["--base", "nonsense"], "--base"),
    (["--base", "ilc"], "--base"),
    (["--mass-range", "7000", "3000"], "--mass-range"),
    (["--reward-weights", "[1, 0.1, 0.1]"], "--reward-weights"),
])
def test_training_cli_rejects_bad_arguments_naming_the_flag(argv, flag, tmp_path, capsys):
    from training.train_residual import main

    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    assert flag in capsys.readouterr().err
    assert not out.exists()  # validated before the run directory is made


def test_training_on_the_elastic_plant_evaluates_on_it_too(tmp_path):
    from training.train_residual import main

    result = main(["--algo", "ppo", "--cable", "elastic", "--total-steps", "64", "--n-envs", "2", "--n-steps", "32",
                   "--batch-size", "32", "--n-epochs", "1", "--net-arch", "8", "--eval-freq", "1000000",
                   "--out", str(tmp_path / "el"), "--no-progress", "--no-tensorboard", "--verbose", "0"])
    assert result["env_kwargs"]["cable"] == "elastic" and result["env_kwargs"]["terminate_on_slack"] is None
    (row,) = result["final_evaluation"]
    assert "snap_events" in row and "dynamic_amplification" in row  # evaluated on the elastic plant


def test_evaluate_on_a_suite_has_a_row_per_controller_task_and_trial(tiny_run, tmp_path):
    from cpmmc_gym.tasks import load_suite
    from training.evaluate import main

    v = load_suite("validation")
    suite = tmp_path / "two.json"
    suite.write_text(json.dumps([v.tasks[30].to_dict(), v.tasks[34].to_dict()]))
    out, _ = tiny_run
    rows = main(["--policy", f"tiny={out / 'best'}", "--suite", str(suite), "--ilc-trials", "2",
                 "--out", str(tmp_path / "ev")])
    assert [(r["controller"], r["task_index"], r["trial"]) for r in rows] == (
        [("PD", 0, 0), ("PD", 1, 0)] + [("ILC (2 trials)", t, k) for t in (0, 1) for k in (0, 1)]
        + [("tiny", 0, 0), ("tiny", 1, 0)])
    lines = (tmp_path / "ev.csv").read_text().strip().splitlines()
    assert lines[0].startswith("controller,task_index,trial") and len(lines) == 1 + 8
    meta = json.loads((tmp_path / "ev.json").read_text())["meta"]
    assert meta["suite"] == "two" and meta["n_tasks"] == 2
