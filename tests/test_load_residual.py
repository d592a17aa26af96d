"""The load-space residual (scale ``{"kind": "load"}``): its action is a load acceleration (docs/model.md s. 12.6).

Physics: on the nominal model at rest on the reference, the map's joint forces plus gravity give the joint
accelerations of the inverse kinematics for that load acceleration (eqs. 32-35), so the load accelerates by
the action and the cranes follow it with the booms in the cables' planes.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401
from cpmmc_gym.controllers import PDController, make_controller
from cpmmc_gym.controllers.residual import (
    LOAD_ACCELERATION_FRACTION,
    ResidualController,
    ResidualRule,
    load_residual_map,
    residual_scale,
)
from cpmmc_gym.runner import run_trial, run_vector_trials
from cpmmc_gym.wrappers import ResidualActionWrapper, ResidualVectorWrapper

LOAD = {"kind": "load"}


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_map_accelerates_the_load_by_the_action_along_the_inverse_kinematics(luffing):
    env = gym.make("CPMMC-v0", luffing=luffing, payload_mass=7000.0)
    _, info = env.reset(seed=0)
    model = env.unwrapped.model
    # the map reads the load of info (a task's nominal load), not the model's own: use another one
    info = {**info, "payload_mass": 4200.0}
    B = load_residual_map(model, info)
    assert B.shape == (model.dof, 3)
    q, P, m = info["q_desired"], info["load_reference"], info["payload_mass"]
    assert m != model.payload_mass
    rest = np.zeros_like(q)
    rng = np.random.default_rng(3)
    for a in rng.uniform(-3.0, 3.0, (4, 3)):
        qdd = model.forward_dynamics(q, rest, model.gravity_vector(q, payload_mass=m) + B @ a, payload_mass=m)
        _, _, qdd_ik = model.joint_trajectory(P, np.zeros(3), a)
        np.testing.assert_allclose(qdd, qdd_ik, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(model.load_acceleration(q, rest, qdd), a, rtol=1e-10, atol=1e-12)
    # linear in the load: M = m J^T J + the cranes' inertias, so B(m) is affine in m
    B2 = load_residual_map(model, {**info, "payload_mass": 2 * m})
    B3 = load_residual_map(model, {**info, "payload_mass": 3 * m})
    assert np.abs(B2 - B).max() > 1.0  # the load's inertia is in the map
    np.testing.assert_allclose(B3 - B2, B2 - B, rtol=1e-10, atol=1e-6)


def test_map_of_a_batch_is_the_map_of_each_env():
    venv = gym.make_vec("CPMMC-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        payload_masses=[3000.0, 5000.0, 10000.0])
    _, info = venv.reset(seed=1)
    model = venv.unwrapped.model
    B = load_residual_map(model, info)
    assert B.shape == (3, 6, 3)
    a = np.array([0.2, -0.1, 0.3])
    for i in range(3):
        one = {k: np.asarray(info[k])[i] for k in ("q_desired", "load_reference", "payload_mass")}
        np.testing.assert_array_equal(load_residual_map(model, one), B[i])
        q, m = one["q_desired"], one["payload_mass"]  # each row at its own load
        qdd = model.forward_dynamics(q, np.zeros(6), model.gravity_vector(q, payload_mass=m) + B[i] @ a,
                                     payload_mass=m)
        np.testing.assert_allclose(model.load_acceleration(q, np.zeros(6), qdd), a, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="one env's info"):
        load_residual_map(model, info, single=True)


def test_wrappers_apply_the_mapped_residual_and_have_a_three_dimensional_action():
    env = gym.make("CPMMC-v0", terminate_on_slack=False)
    w = ResidualActionWrapper(env, PDController.from_env(env), scale=LOAD)
    assert w.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    _, info = w.reset(seed=0)
    s = LOAD_ACCELERATION_FRACTION * env.unwrapped.model.params.gravity
    a = np.array([0.4, -2.0, 0.1])  # the second entry is clipped to -1
    for k in range(5):  # the map of the step acted on, not of the reset
        expected = w.base_torque() + load_residual_map(env.unwrapped.model, info) @ (s * np.clip(a, -1, 1))
        _, _, _, _, info2 = w.step(a)
        np.testing.assert_allclose(info2["tau_applied"], expected, rtol=1e-12, atol=1e-9)
        assert info2["k"] == k + 1
        info = info2

    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", terminate_on_slack=False)
    vw = ResidualVectorWrapper(venv, make_controller("pd", venv), scale=LOAD)
    assert vw.action_space.shape == (2, 3) and vw.single_action_space.shape == (3,)
    _, vinfo = vw.reset(seed=0)
    acts = np.array([[0.4, -0.5, 0.1], [0.0, 0.2, -0.3]])
    expected = vw.base_torque() + np.einsum("nij,nj->ni", load_residual_map(venv.unwrapped.model, vinfo), s * acts)
    _, _, _, _, vinfo2 = vw.step(acts)
    np.testing.assert_allclose(vinfo2["tau_applied"], expected, rtol=1e-12, atol=1e-9)


class ConstantPolicy:
    def __init__(self, a):
        self.a = np.asarray(a, dtype=np.float32)

    def predict(self, obs, deterministic=True):
        obs = np.asarray(obs)
        return (np.broadcast_to(self.a, obs.shape[:-1] + self.a.shape).copy(), None)


def test_controller_runs_single_and_vector_alike():
    a = [0.05, -0.03, 0.02]
    env = gym.make("CPMMC-v0", terminate_on_slack=False)
    ctrl = ResidualController(PDController.from_env(env), ConstantPolicy(a), 6, scale=LOAD, model=env.unwrapped.model)
    single = run_trial(env, ctrl, seed=0)
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", terminate_on_slack=False)
    vctrl = ResidualController(make_controller("pd", venv), ConstantPolicy(a), 6, scale=LOAD,
                               model=venv.unwrapped.model)
    (vec, _), = zip(*run_vector_trials(venv, vctrl, 1, seed=0))
    np.testing.assert_allclose(vec.log["tau"], single.log["tau"], rtol=1e-9, atol=1e-6)
    # a load acceleration straight up lifts the load above PD's on the same trial
    up = run_trial(env, ResidualController(PDController.from_env(env), ConstantPolicy([0, 0, 0.05]), 6, scale=LOAD,
                                           model=env.unwrapped.model), seed=0)
    pd = run_trial(env, PDController.from_env(env), seed=0)
    assert up.log["load_position"][-1, 2] > pd.log["load_position"][-1, 2]


@pytest.mark.parametrize("bad", [{"kind": "load", "acceleration_fraction": 0.0},
                                 {"kind": "load", "acceleration_fraction": float("nan")},
                                 {"kind": "load", "acceleration_fraction": True},
                                 {"kind": "load", "slewing": 1.0}])
def test_bad_load_scales_are_refused_naming_the_entry(bad):
    model = gym.make("CPMMC-v0").unwrapped.model
    with pytest.raises(ValueError, match="acceleration_fraction"):
        residual_scale(bad, model)


def test_load_residual_needs_its_model_the_steps_info_and_no_features():
    env = gym.make("CPMMC-v0")
    model = env.unwrapped.model
    np.testing.assert_allclose(residual_scale({"kind": "load", "acceleration_fraction": 0.2}, model),
                               0.2 * model.params.gravity)
    with pytest.raises(ValueError, match="needs the env's model"):
        ResidualRule(None, LOAD, dof=6)
    rule = ResidualRule(None, LOAD, model=model)
    assert rule.action_dim == 3
    with pytest.raises(ValueError, match="needs the step's info"):
        rule.torque(np.zeros(6), np.zeros(3), 0)
    with pytest.raises(ValueError, match="missing.*load_reference"):
        rule.torque(np.zeros(6), np.zeros(3), 0, {"q_desired": np.zeros(6), "payload_mass": 3000.0})
    with pytest.raises(ValueError, match="shape"):
        _, info = env.reset(seed=0)
        rule.torque(np.zeros(6), np.zeros(6), 0, info)
    from cpmmc_gym.controllers import PolicyFeatures

    with pytest.raises(ValueError, match="load-space residual"):
        ResidualController(None, ConstantPolicy([0, 0, 0]), 6, scale=LOAD, model=model,
                           features=PolicyFeatures(["feedforward"], model))


def test_training_with_a_load_scale_saves_a_policy_that_loads_and_acts(tmp_path, capsys):
    from training.train_residual import main
    from training.common import load_controller

    out = tmp_path / "ppo_load"
    main(["--algo", "ppo", "--scale", "load", "--total-steps", "64", "--n-envs", "2", "--n-steps", "32",
          "--batch-size", "32", "--n-epochs", "1", "--net-arch", "16", "--eval-freq", "1000000", "--out", str(out),
          "--no-progress", "--no-tensorboard", "--verbose", "0"])
    cfg = json.loads((out / "final" / "policy.json").read_text())
    assert cfg["scale"] == LOAD
    env = gym.make("CPMMC-v0", terminate_on_slack=False)
    ctrl = load_controller(out / "final", env)
    assert ctrl.rule.action_dim == 3 and ctrl.policy.action_space.shape == (3,)
    res = run_trial(env, ctrl, seed=0)
    assert np.isfinite(res.log["tau"]).all()
    with pytest.raises(SystemExit) as exc:
        main(["--scale", "load", "--policy-features", "feedforward", "--out", str(tmp_path / "bad"), "--no-progress"])
    assert exc.value.code == 2 and "--policy-features" in capsys.readouterr().err
