"""PD baseline, feedforward and the trial runner (cpmmc_gym.controllers, cpmmc_gym.runner)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.controllers import Controller, Feedforward, PDController, paper_gains, plant_scaled_gains
from cpmmc_gym.runner import run_trial, run_trials


def make_env(**kw):
    kw.setdefault("duration", 0.3)
    return gym.make("CPMMC-v0", disable_env_checker=True, **kw)


class Recorder(Controller):
    """Zero-gain PD that records the trial indices the runner hands it."""

    def __init__(self, env):
        self.pd = PDController.from_env(env, gains="paper")
        self.dof = self.pd.dof
        self.trials = []
        self.ended = 0

    def begin_trial(self, trial, info=None, index=0):
        self.trials.append(trial)

    def act(self, obs, info, index=0):
        return self.pd.act(obs, info)

    def end_trial(self, trial_log, index=0):
        self.ended += 1


def test_pd_is_feedforward_plus_pd_terms():
    env = make_env()
    u = env.unwrapped
    pd = PDController.from_env(env, gains="plant", feedforward="gravity")
    obs, info = env.reset(seed=0)
    obs, *_, info = env.step(pd.act(obs, info))
    obs, *_, info = env.step(pd.act(obs, info))
    lay = u.observation_structure
    e = obs[lay["joint_error"]].astype(float)
    ed = obs[lay["joint_velocity_error"]].astype(float)
    assert np.abs(e).max() > 0  # a real test: the state is off the reference
    expected = u.model.gravity_vector(info["q_desired"]) + pd.kp * e + pd.kd * ed
    np.testing.assert_allclose(pd.act(obs, info), expected, rtol=1e-12, atol=1e-9)


def test_paper_gains_are_eq99():
    kp, kd = paper_gains(6)
    np.testing.assert_array_equal(kp, [3000, 3000, 3000, 1500, 1500, 1500])
    np.testing.assert_array_equal(kp, 2 * kd)
    kp9, kd9 = paper_gains(9)
    assert kp9.shape == (9,) and kp9[6] == 1500 and kd9[6] == 750


def test_plant_gains_can_be_tuned_for_another_payload():
    light, heavy = make_env(payload_mass=3000.0), make_env(payload_mass=10000.0)
    kp3, _ = plant_scaled_gains(light.unwrapped.model)
    kp10_as_3, _ = plant_scaled_gains(heavy.unwrapped.model, payload_mass=3000.0)
    kp10, _ = plant_scaled_gains(heavy.unwrapped.model)
    np.testing.assert_allclose(kp10_as_3, kp3)
    assert (kp10[3:6] > 2 * kp3[3:6]).all()  # cables carry the load: heavier plant, larger gains
    pd = PDController.from_env(heavy, gains="plant", gain_payload_mass=3000.0)
    np.testing.assert_allclose(pd.kp, kp3)
    with pytest.raises(ValueError, match="omega"):
        plant_scaled_gains(light.unwrapped.model, omega=0.0)


def test_pd_bad_arguments():
    env = make_env()
    with pytest.raises(ValueError, match="gains"):
        PDController.from_env(env, gains="nope")
    model, layout = env.unwrapped.model, env.unwrapped.observation_structure
    with pytest.raises(ValueError, match=r"kp must be finite and >= 0"):
        PDController(model, -1.0, 1.0, layout)
    with pytest.raises(ValueError, match=r"kd must be a scalar or an array of shape \(6,\)"):
        PDController(model, 1.0, [1.0, 2.0], layout)
    with pytest.raises(ValueError, match="observation_structure"):
        PDController(model, 1.0, 1.0, {"q": slice(0, 6)})
    with pytest.raises(ValueError, match="feedforward"):
        Feedforward(env.unwrapped.model, "magic")


def test_feedforward_kinds_and_cache():
    env = make_env()
    u = env.unwrapped
    _, info = env.reset(seed=0)
    g = Feedforward(u.model, "gravity")
    np.testing.assert_allclose(g(info), u.model.gravity_vector(info["q_desired"]))
    calls = []
    real = u.model.gravity_vector

    def counting(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    u.model.gravity_vector = counting
    try:
        first = g(info)
        np.testing.assert_array_equal(g(info), first)
        assert calls == []  # memoised per env and step: the same desired state is not recomputed
        moved = dict(info, q_desired=info["q_desired"] + 0.01)
        np.testing.assert_allclose(g(moved), real(moved["q_desired"]))
        assert len(calls) == 1  # a new desired state (a new path or task) misses the memo
        heavy = dict(info, payload_mass=2 * u.model.payload_mass)
        np.testing.assert_allclose(g(heavy), real(info["q_desired"], payload_mass=heavy["payload_mass"]))
    finally:
        del u.model.gravity_vector
    idyn = Feedforward(u.model, "inverse_dynamics")(info)
    np.testing.assert_allclose(
        idyn, u.model.inverse_dynamics(info["q_desired"], info["qdot_desired"], info["qddot_desired"])
    )
    np.testing.assert_array_equal(Feedforward(u.model, "none")(info), np.zeros(u.model.dof))


def test_runner_passes_trial_indices():
    env = make_env(duration=0.05)
    rec = Recorder(env)
    res = run_trials(env, rec, 3, seed=0)
    assert rec.trials == [0, 1, 2] and [r.trial for r in res] == [0, 1, 2] and rec.ended == 3
    run_trials(env, rec, 2)  # unseeded: the env's count continues
    assert rec.trials[-2:] == [3, 4]
    run_trials(env, rec, 2, start_trial=7)  # options={"trial": 7} restarts the count there
    assert rec.trials[-2:] == [7, 8]
    run_trial(env, rec, seed=1)  # a seeded reset is a new experiment
    assert rec.trials[-1] == 0
    run_trial(env, rec, options={"trial": 4})
    assert rec.trials[-1] == 4
    with pytest.raises(ValueError, match="n_trials"):
        run_trials(env, rec, 0)
    with pytest.raises(ValueError, match="start_trial"):
        run_trials(env, rec, 1, start_trial=-1)


def test_runner_result_is_the_env_log():
    env = make_env(duration=0.1)
    pd = PDController.from_env(env, gains="plant")
    res = run_trial(env, pd, seed=0)
    assert res.termination_reason is None
    assert res.log["tau"].shape == (10, 6) and res.metrics["steps"] == 10
    assert res.wall_time > 0


def test_nine_input_pd_runs():
    env = make_env(luffing="actuated", duration=0.2)
    for gains in ("paper", "plant"):
        pd = PDController.from_env(env, gains=gains)
        assert pd.dof == 9
        res = run_trial(env, pd, seed=0)
        assert res.log["tau"].shape == (20, 9)
        assert res.termination_reason is None
        assert res.metrics["max_load_error"] < 0.1
