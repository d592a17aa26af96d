"""Residual combinator, residual action wrapper and the fixed observation normalisation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cpmmc_gym  # noqa: F401
from cpmmc_gym.controllers.pd import PDController
from cpmmc_gym.controllers.residual import (
    ResidualController,
    default_residual_scale,
    plant_residual_scale,
    residual_scale,
    residual_torque,
)
from cpmmc_gym.runner import run_trial
from cpmmc_gym.wrappers import ObservationScaler, ResidualActionWrapper, ScaledObservation


class ZeroPolicy:
    """An SB3-like policy that always answers 0."""

    def __init__(self, dof=6):
        self.dof = dof
        self.calls = 0

    def predict(self, obs, deterministic=True):
        self.calls += 1
        return np.zeros(self.dof, dtype=np.float32), None


def make_env(**kw):
    kw.setdefault("terminate_on_slack", False)
    return gym.make("CPMMC-v0", **kw)


def test_zero_policy_residual_equals_its_base():
    env = make_env()
    base_alone = run_trial(env, PDController.from_env(env), seed=0)
    env2 = make_env()
    pol = ZeroPolicy()
    combo = ResidualController(PDController.from_env(env2), pol, 6, scale=plant_residual_scale(env2.unwrapped.model),
                               obs_transform=ObservationScaler.from_env(env2))
    res = run_trial(env2, combo, seed=0)
    assert pol.calls == base_alone.metrics["steps"] == 400
    for key, a in base_alone.log.items():
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, res.log[key], err_msg=key)
    assert res.metrics == base_alone.metrics


def test_wrapper_with_zero_action_equals_base_and_space_is_unit_box():
    env = make_env()
    ref = run_trial(env, PDController.from_env(env), seed=0)
    inner = make_env()
    w = ResidualActionWrapper(inner, PDController.from_env(inner), scale="plant")
    assert w.action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    obs, info = w.reset(seed=0)
    while True:
        obs, r, term, trunc, info = w.step(np.zeros(6, dtype=np.float32))
        if term or trunc:
            break
    np.testing.assert_array_equal(info["trial_log"]["tau"], ref.log["tau"])
    np.testing.assert_array_equal(info["trial_log"]["load_position"], ref.log["load_position"])


def test_wrapper_applies_scaled_residual():
    inner = make_env()
    w = ResidualActionWrapper(inner, None, scale="plant")
    w.reset(seed=0)
    a = np.array([0.5, -0.5, 0.0, -1.0, -0.2, 3.0])  # the 3.0 is clipped to 1
    *_, info = w.step(a)
    expected = plant_residual_scale(inner.unwrapped.model) * np.clip(a, -1, 1)
    np.testing.assert_allclose(info["tau_applied"], expected)


@pytest.mark.parametrize("base", ["pd", None])
def test_residual_wrapper_passes_gymnasium_check_env(base):
    inner = make_env()
    w = ResidualActionWrapper(inner, PDController.from_env(inner) if base else None, scale="plant")
    check_env(w, skip_render_check=True)
    check_env(ScaledObservation(w), skip_render_check=True)


def test_scales():
    env = make_env(payload_mass=10000.0)
    m = env.unwrapped.model
    s = plant_residual_scale(m)
    np.testing.assert_allclose(s, [1e4] * 3 + [0.5 * 9.81 * 1e4] * 3)
    batch = plant_residual_scale(dof=6, payload_mass=np.array([3000.0, 10000.0]))
    assert batch.shape == (2, 6)
    np.testing.assert_allclose(batch[1], s)
    np.testing.assert_array_equal(residual_scale(None, m), default_residual_scale(6))
    np.testing.assert_array_equal(residual_scale("plant", m), s)
    np.testing.assert_array_equal(residual_scale(2.0, m), np.full(6, 2.0))
    with pytest.raises(ValueError, match="scale"):
        residual_scale("huge", m)
    with pytest.raises(ValueError, match="payload_mass"):
        plant_residual_scale(dof=6, payload_mass=-1.0)
    with pytest.raises(ValueError, match="shape"):
        residual_torque(np.zeros(6), np.zeros(5), s)
    with pytest.raises(ValueError, match="finite"):
        residual_torque(np.zeros(6), np.full(6, np.nan), s)
    # batched combination
    tau = residual_torque(np.zeros((2, 6)), np.ones((2, 6)), batch)
    np.testing.assert_array_equal(tau, batch)


def test_observation_scaler_is_order_one_on_the_pd_trial_and_round_trips():
    env = make_env()
    sc = ObservationScaler.from_env(env)
    pd = PDController.from_env(env)
    obs, info = env.reset(seed=0)
    xs = [sc(obs)]
    while True:
        obs, r, term, trunc, info = env.step(pd.act(obs, info))
        xs.append(sc(obs))
        if term or trunc:
            break
    x = np.array(xs)
    assert x.dtype == np.float32
    assert np.abs(x).max() < 3.0  # physically scaled: the PD trial stays of order one
    assert np.abs(x).max() > 0.5
    sc2 = ObservationScaler.from_dict(sc.to_dict())
    np.testing.assert_array_equal(sc2(obs), sc(obs))
    with pytest.raises(ValueError):
        ObservationScaler([0.0, 1.0], [1.0, 0.0])


def test_plant_scale_with_custom_entries():
    m = make_env(payload_mass=5000.0).unwrapped.model
    s = residual_scale({"kind": "plant", "slewing": 2000.0}, m)
    np.testing.assert_allclose(s, [2000.0] * 3 + [0.5 * 9.81 * 5000.0] * 3)
    np.testing.assert_allclose(residual_scale({"kind": "plant", "winch_fraction": 0.1}, m)[3:], 0.1 * 9.81 * 5000.0)
    with pytest.raises(ValueError, match="scale dict"):
        residual_scale({"kind": "plant", "bogus": 1.0}, m)


def test_freeze_base_keeps_a_learnt_ilc_memory_across_seeded_episodes():
    """freeze_base=True: a learnt ILC replays its memory; a seeded reset (trial 0) must not clear it."""
    from cpmmc_gym.controllers import RobustILC
    from cpmmc_gym.runner import run_trials

    learn_env = gym.make("CPMMC-v0", duration=0.3)
    ilc = RobustILC.from_env(learn_env)
    run_trials(learn_env, ilc, 3, seed=0)
    memory = ilc.memory()[0].copy()
    wrapped = ResidualActionWrapper(gym.make("CPMMC-v0", duration=0.3), ilc, freeze_base=True)
    logs = []
    for _ in range(2):
        wrapped.reset(seed=0)
        while True:
            *_, terminated, truncated, info = wrapped.step(np.zeros(6))
            if terminated or truncated:
                break
        logs.append(info["trial_log"]["tau"])
    np.testing.assert_array_equal(ilc.memory()[0], memory)
    np.testing.assert_array_equal(logs[0], logs[1])
    assert ilc.trial == 3


def test_vector_wrapper_zero_residual_equals_the_base_on_each_env_with_gymnasium_loops():
    """A CleanRL-style loop on the native vector env: [-1, 1] actions, autoresets, base driven per env."""
    from cpmmc_gym.controllers import make_controller
    from cpmmc_gym.wrappers import ResidualVectorWrapper

    masses = [3000.0, 8000.0]
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", payload_masses=masses,
                        terminate_on_slack=False, duration=0.5)
    w = ResidualVectorWrapper(venv, make_controller("pd", venv), scale="plant")
    assert w.action_space == gym.spaces.Box(-1.0, 1.0, (2, 6), np.float32)
    obs, info = w.reset(seed=0)
    q = [[info["q"][i].copy()] for i in range(2)]
    ends = 0
    for _ in range(2 * 50 + 1):  # two trials of 50 steps and the autoreset step between them
        obs, r, term, trunc, info = w.step(np.zeros((2, 6), np.float32))
        ends += int((term | trunc).sum())
        for i in range(2):
            q[i].append(info["q"][i].copy())
    assert ends == 4
    for i, m in enumerate(masses):
        env = make_env(payload_mass=m, duration=0.5)
        res = run_trial(env, PDController.from_env(env), seed=0)
        np.testing.assert_allclose(np.array(q[i][:51]), res.log["q"], rtol=0, atol=1e-12)
    scaled = ResidualVectorWrapper(venv, None, scale="plant")
    scaled.reset(seed=0)
    np.testing.assert_allclose(scaled.rule.scales([0, 1]), plant_residual_scale(dof=6, payload_mass=np.array(masses)))


@pytest.mark.parametrize("bad", [np.ones(6, dtype=complex), np.ma.masked_array(np.zeros(6), mask=[1, 0, 0, 0, 0, 0]),
                                 np.array(["a"] * 6, dtype=object), "000000", [np.nan] * 6, np.zeros(5)])
def test_residual_rule_rejects_non_real_or_malformed_actions(bad):
    env = make_env()
    w = ResidualActionWrapper(env, PDController.from_env(env), scale="plant")
    w.reset(seed=0)
    with pytest.raises(ValueError, match="residual action"):
        w.step(bad)


def test_residual_controller_resolves_scale_specs():
    env = make_env(payload_mass=5000.0)
    m = env.unwrapped.model
    pol = ZeroPolicy()
    c = ResidualController(None, pol, 6, scale="plant", model=m)
    np.testing.assert_array_equal(c.scale, plant_residual_scale(m))
    c = ResidualController(None, pol, 6, scale={"kind": "plant", "winch_fraction": 0.1}, model=m)
    np.testing.assert_allclose(c.scale[3:], 0.1 * m.params.gravity * 5000.0)
    np.testing.assert_array_equal(ResidualController(None, pol, 6, scale="default").scale, default_residual_scale(6))
    np.testing.assert_array_equal(ResidualController(None, pol, 6, scale=3.0).scale, np.full(6, 3.0))
    with pytest.raises(ValueError, match="model"):
        ResidualController(None, pol, 6, scale="plant")
    with pytest.raises(ValueError):
        ResidualController(None, pol, 6, scale=[np.nan] * 6)
    with pytest.raises(ValueError):
        residual_scale({"kind": "plant", "bogus": 1.0}, m)


def test_plant_scale_uses_the_models_gravity():
    from cpmmc_gym import CPMMCModel
    from cpmmc_gym.params import CPMMCParams

    moon = CPMMCModel(CPMMCParams(payload_mass=3000.0, gravity=1.62))
    np.testing.assert_allclose(plant_residual_scale(moon)[3:], 0.5 * 1.62 * 3000.0)
    np.testing.assert_allclose(residual_scale("plant", moon, payload_mass=np.array([1000.0, 2000.0]))[:, 3],
                               [0.5 * 1.62 * 1000.0, 0.5 * 1.62 * 2000.0])
