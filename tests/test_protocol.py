"""One controller protocol: a controller written here, in the test module only, runs in the single runner, the
vector runner (native and Gymnasium's sync vector env), the benchmark and as a residual training base."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401
from cpmmc_gym.controllers import Controller, joint_errors, make_controller
from cpmmc_gym.runner import run_trials, run_vector_trials

SPEC = "test_protocol:ToyPD"  # tests/ is on sys.path while pytest runs this module


class ToyPD(Controller):
    """A user controller: gravity feedforward at the env's load plus fixed PD gains, written with ``act`` only."""

    def __init__(self, env):
        u = env.unwrapped if hasattr(env.unwrapped, "model") else env.unwrapped.envs[0].unwrapped
        self.model = u.model
        self.layout = u.observation_structure
        self.dof = self.model.dof
        self.kp = np.array([4e4] * 3 + [3e4] * (self.dof - 3))
        self.kd = self.kp / 2
        self.begun: dict[int, list[int]] = {}
        self.ended: dict[int, int] = {}

    def begin_trial(self, trial, info=None, index=0):
        self.begun.setdefault(index, []).append(int(trial))

    def act(self, obs, info, index=0):
        e, ed = joint_errors(obs, self.layout)
        return self.model.gravity_vector(info["q_desired"], payload_mass=info["payload_mass"]) + self.kp * e + self.kd * ed

    def end_trial(self, trial_log, index=0):
        assert trial_log is not None and trial_log["trial"] == self.begun[index][-1]
        self.ended[index] = self.ended.get(index, 0) + 1


class ToyBatchPD(ToyPD):
    """The same law written with ``act_batch`` only (the single-env ``act`` comes from the protocol)."""

    act = Controller.act

    def act_batch(self, obs, info, indices=None):
        e, ed = joint_errors(obs, self.layout)
        return self.model.gravity_vector(info["q_desired"], payload_mass=info["payload_mass"]) + self.kp * e + self.kd * ed


def _single(mass, n_trials=2, cls=ToyPD):
    env = gym.make("CPMMC-v0", payload_mass=mass, terminate_on_slack=False, duration=0.5)
    ctrl = cls(env)
    return run_trials(env, ctrl, n_trials, seed=0), ctrl


@pytest.mark.parametrize("cls", [ToyPD, ToyBatchPD])
def test_toy_controller_runs_in_the_single_runner(cls):
    results, ctrl = _single(3000.0, cls=cls)
    assert [r.trial for r in results] == [0, 1] and ctrl.begun == {0: [0, 1]} and ctrl.ended == {0: 2}
    assert results[0].metrics["max_load_error"] < 0.5


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_toy_controller_runs_in_the_vector_runner_and_matches_single_envs(mode):
    masses = [3000.0, 6000.0]
    if mode == "sync":
        venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="sync",
                            vector_kwargs={}, terminate_on_slack=False, duration=0.5)
        masses = [3000.0, 3000.0]
    else:
        venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode=mode, payload_masses=masses,
                            terminate_on_slack=False, duration=0.5)
    ctrl = make_controller(SPEC, venv)
    results = run_vector_trials(venv, ctrl, 2, seed=0)
    assert ctrl.begun == {0: [0, 1], 1: [0, 1]} and ctrl.ended == {0: 2, 1: 2}
    for i, m in enumerate(masses):
        single, _ = _single(m)
        for vec_res, one in zip(results[i], single):
            assert vec_res.env_index == i and vec_res.trial == one.trial
            np.testing.assert_allclose(vec_res.log["q"], one.log["q"], rtol=0, atol=1e-12)


def test_toy_controller_runs_in_the_benchmark():
    from baselines.benchmark import run_benchmark

    rows = run_benchmark([("toy", SPEC)], episodes=2, env_kwargs={"duration": 0.5})
    assert [r["controller"] for r in rows] == ["toy", "toy"] and [r["episode"] for r in rows] == [0, 1]


def test_toy_controller_serves_as_a_residual_training_base(tmp_path):
    pytest.importorskip("stable_baselines3")
    from training.train_residual import main
    from training.vec_env import ResidualVecEnv

    venv = ResidualVecEnv(2, base=SPEC, obs_scaler=None, seed=0, terminate_on_slack=False, duration=0.5)
    venv.reset()
    _, _, done, _ = venv.step(np.zeros((2, 6), np.float32))
    assert not done.any() and venv.base.begun == {0: [0], 1: [0]}
    result = main(["--algo", "ppo", "--base", SPEC, "--total-steps", "64", "--n-envs", "2", "--n-steps", "32",
                   "--batch-size", "32", "--n-epochs", "1", "--net-arch", "8", "--eval-freq", "1000000",
                   "--out", str(tmp_path / "run"), "--no-progress", "--no-tensorboard", "--verbose", "0"])
    assert result["base"] == SPEC and result["timesteps"] >= 64


def test_gymnasium_sync_vector_env_of_task_envs_runs_when_episodes_end_apart():
    """Gymnasium stacks the dict entries of ``info`` (``task``, ``trial_metrics``) key by key: the runner and
    the residual vector wrapper must slice them per env, also on the steps where only some envs act."""
    from cpmmc_gym.controllers.base import env_info
    from cpmmc_gym.wrappers import ResidualVectorWrapper

    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="sync", task="train", terminate_on_slack=False)
    results = run_vector_trials(venv, make_controller("pd", venv), 2, seed=3)
    durations = [[r.log["t"][-1] for r in per] for per in results]
    assert durations[0][0] != durations[1][0]  # the two envs' first trials end apart
    for per in results:
        assert len(per) == 2 and all(np.isfinite(r.metrics["max_load_error"]) for r in per)
    _, info = venv.reset(seed=3)
    one = gym.make("CPMMC-v0", task="train")
    assert set(env_info(info, 1)["task"]) == set(one.reset(seed=0)[1]["task"])
    w = ResidualVectorWrapper(venv, make_controller("pd", venv), scale="plant")
    w.reset(seed=3)
    ends = 0
    for _ in range(int(max(d[0] for d in durations) / 0.01) + 5):
        _, _, term, trunc, _ = w.step(np.zeros((2, 6)))
        ends += int(np.sum(term | trunc))
    assert ends >= 2
