"""Tasks in the envs (issue 9, docs/model.md s. 12.6): CPMMCTasks-v0, task=, per-env tasks, preview, actuators."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401
from cpmmc_gym.actuators import ActuatorDynamics
from cpmmc_gym.controllers import make_controller
from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv
from cpmmc_gym.runner import run_trials
from cpmmc_gym.tasks import DisturbanceSpec, HelixParameters, ModelError, Task, TaskSuite, load_suite

QUIET = DisturbanceSpec(amplitude_scale=1.0)  # eq. 98, no noise


def quiet_task(**changes) -> Task:
    base = Task(path=HelixParameters(), duration=2.0, payload_mass=3000.0, disturbance=QUIET)
    return replace(base, **changes)


def noise_free_suite() -> TaskSuite:
    """Three validation tasks without any noise (so that single and vector envs must agree exactly)."""
    tasks = load_suite("validation").tasks[:3]
    out = [replace(t, observation_noise_std=0.0,
                   disturbance=replace(t.disturbance, noise_std_slewing=0.0, noise_std_cable=0.0)) for t in tasks]
    return TaskSuite("quiet", tuple(out))


def test_tasks_env_passes_both_env_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("CPMMCTasks-v0")
    with pytest.warns(UserWarning, match="normalized"):
        check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    assert env.observation_space.shape == (4 * 6 + 7 + 3 * 3 * 6 + 6 + 1,)


def test_fixed_task_equals_the_plain_env_with_the_same_arguments():
    """task=Task builds the same trial as the explicit arguments: the table plumbing loses nothing."""
    task = quiet_task()
    a = CPMMCEnv(task=task)
    b = CPMMCEnv(reference=task.build_path(), duration=task.duration, payload_mass=task.payload_mass,
                 disturbance=task.disturbance.repetitive(6))
    la = run_trials(a, make_controller("ct", a), 1)[0].log
    lb = run_trials(b, make_controller("ct", b), 1)[0].log
    for key in ("q", "qdot", "tau", "cable_tensions", "load_position"):
        np.testing.assert_allclose(la[key], lb[key], rtol=0, atol=1e-9, err_msg=key)
    assert Task.from_dict(la["task"]) == task and la["task_index"] == 0


def test_model_error_the_plant_integrates_the_true_load_and_controllers_see_the_nominal_one():
    task = quiet_task(model_error=ModelError(payload_mass_ratio=1.3))
    env = CPMMCEnv(task=task)
    _, info = env.reset(seed=0)
    assert info["payload_mass"] == 3000.0
    assert env.true_params.payload_mass == pytest.approx(3900.0)
    # the heavier plant sags under computed torque of the lighter model: the cables pay out (l grows)
    log = run_trials(env, make_controller("ct", env), 1)[0].log
    exact = CPMMCEnv(task=quiet_task())
    log0 = run_trials(exact, make_controller("ct", exact), 1)[0].log
    assert np.max(np.abs(log["load_position"] - log["load_reference"])) > 5 * np.max(
        np.abs(log0["load_position"] - log0["load_reference"]))
    # ... and it hangs low: the 30 % heavier load runs below the reference, the exact one does not
    assert np.mean(log["load_position"][:, 2] - log["load_reference"][:, 2]) < -0.01
    assert abs(np.mean(log0["load_position"][:, 2] - log0["load_reference"][:, 2])) < 0.01


def test_single_env_cycles_a_suite_and_options_pick_a_task():
    env = CPMMCEnv(task="validation")
    seen = []
    env.reset(seed=3)
    seen.append(env.task)
    for _ in range(2):
        env.reset()
        seen.append(env.task)
    suite = load_suite("validation")
    assert seen == list(suite.tasks[:3])
    _, info = env.reset(options={"task": 17})
    assert info["task_index"] == 17 and env.task == suite.tasks[17]
    assert env.n_steps == suite.tasks[17].n_steps()
    for bad in (50, -1, 2.0, True):
        with pytest.raises(ValueError, match=r"options\['task'\] must be an integer in \[0, 50\)"):
            env.reset(options={"task": bad})
    sampled = CPMMCEnv(task="train")
    with pytest.raises(ValueError, match="options"):
        sampled.reset(options={"task": 0})


def test_sampled_tasks_are_reproducible_from_the_seed_and_differ_between_trials():
    a, b = CPMMCEnv(task="train"), CPMMCEnv(task="train")
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    np.testing.assert_array_equal(oa, ob)
    first = a.task
    assert first == b.task
    a.reset()
    assert a.task != first


def test_vector_env_equals_single_envs_on_a_noise_free_suite():
    suite = noise_free_suite()
    venv = CPMMCVectorEnv(num_envs=3, task=suite, reference_preview=(0, 5))
    results = run_trials(venv, make_controller("ct", venv), 1)
    for i, rs in enumerate(results):
        assert rs[0].log["task_index"] == i
        single = CPMMCEnv(task=suite.tasks[i], reference_preview=(0, 5))
        ls = run_trials(single, make_controller("ct", single), 1)[0].log
        np.testing.assert_allclose(rs[0].log["q"], ls["q"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(rs[0].log["tau"], ls["tau"], rtol=0, atol=1e-6)
        assert len(rs[0].log["t"]) == suite.tasks[i].n_steps() + 1


def test_vector_env_takes_a_suite_in_strides_and_reports_the_nominal_loads():
    suite = load_suite("validation")
    venv = CPMMCVectorEnv(num_envs=4, task="validation")
    _, infos = venv.reset(seed=0)
    assert infos["task_index"].tolist() == [0, 1, 2, 3]
    np.testing.assert_array_equal(infos["payload_mass"], [t.payload_mass for t in suite.tasks[:4]])
    _, infos = venv.reset()
    assert infos["task_index"].tolist() == [4, 5, 6, 7]
    _, infos = venv.reset(seed=1)
    assert infos["task_index"].tolist() == [0, 1, 2, 3]
    fresh = CPMMCVectorEnv(num_envs=4, task="validation")
    results = run_trials(fresh, make_controller("pd", fresh), 2)
    assert [r.log["task_index"] for rs in results for r in rs] == [0, 4, 1, 5, 2, 6, 3, 7]


def test_the_preview_is_the_reference_ahead_in_the_joint_frame():
    env = CPMMCEnv(task=quiet_task(duration=1.0), reference_preview=(0, 10, 25))
    obs, _ = env.reset(seed=0)
    lay = env.observation_structure
    jr = env.joint_reference
    K = env.n_steps
    ct = make_controller("ct", env)
    _, info = env.reset(seed=0)
    ct.begin_trial(0, info, 0)
    integral = np.zeros(6)
    for k in range(K):
        for h in (0, 10, 25):
            r = min(k + h, K)
            np.testing.assert_allclose(obs[lay[f"preview_q_{h}"]], jr.q[r] - jr.q[k], atol=1e-5)
            np.testing.assert_allclose(obs[lay[f"preview_qdot_{h}"]], jr.q_dot[r], atol=1e-5)
            np.testing.assert_allclose(obs[lay[f"preview_qddot_{h}"]], jr.q_ddot[r], rtol=1e-6, atol=1e-4)
        assert obs[lay["nominal_payload_mass"]][0] == pytest.approx(3.0)
        # the integral of the observed joint error so far (rectangle rule over the steps taken)
        np.testing.assert_allclose(obs[lay["joint_error_integral"]], integral, rtol=1e-5, atol=1e-9)
        obs, _, term, trunc, info = env.step(ct.act(obs, info, 0))
        integral = integral + env.dt * obs[lay["joint_error"]].astype(np.float64)
        assert not term
    assert trunc


def test_friction_and_lag_act_between_the_command_and_the_joints():
    dyn = ActuatorDynamics(winch_viscous_friction=400.0, slewing_coulomb_friction=300.0, winch_lag=0.05)
    env = CPMMCEnv(actuator_dynamics=dyn, duration=0.5)
    obs, info = env.reset(seed=0)
    u = np.asarray(make_controller("ct", env).act(obs, info, 0))
    qdots, taus = [], []
    for _ in range(env.n_steps):
        qdots.append(info["qdot"].copy())
        obs, _, term, trunc, info = env.step(u)
        taus.append(info["tau_applied"].copy())
    taus, qdots = np.array(taus), np.array(qdots)
    # step 0 starts in steady state with the command; the winch force then stays the command (the lag's
    # input is constant) minus the viscous friction at each step's start velocity
    np.testing.assert_allclose(taus[:, 3:6], u[3:6] - 400.0 * qdots[:, 3:6], rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(taus[:, :3], u[:3] - 300.0 * np.tanh(qdots[:, :3] / dyn.friction_velocity),
                               rtol=1e-12, atol=1e-6)
    # friction never does positive work on the joints
    assert np.all((taus - u) * qdots <= 1e-9)


def test_task_arguments_conflict_and_bad_tasks_raise_naming_the_parameter():
    with pytest.raises(ValueError, match="duration is defined by the task"):
        CPMMCEnv(task="validation", duration=5.0)
    with pytest.raises(ValueError, match="payload_mass_range"):
        CPMMCVectorEnv(num_envs=2, task="validation", payload_mass_range=(2000.0, 3000.0))
    with pytest.raises(ValueError, match="unknown suite 'nope'"):
        CPMMCEnv(task="nope")
    with pytest.raises(ValueError, match="task must be a Task"):
        CPMMCEnv(task=3)
    elastic_task = quiet_task(model_error=ModelError(rope_stiffness=2e7))
    with pytest.raises(ValueError, match="cable='elastic'"):
        CPMMCEnv(task=elastic_task).reset(seed=0)
    # (the elastic plant's own errors are in tests/test_env_elastic.py, which compiles its kernels anyway)
    with pytest.raises(ValueError, match="reference_preview"):
        CPMMCEnv(task=quiet_task(), reference_preview=(5, 5))
