"""CPMMC-v0, the single env: registration, the Gymnasium/SB3 contract, the
trial loop, logs and metrics, safety terminations and input validation.

Physics is checked against physics: the reference against eq. 97 written out
here, the disturbance against eq. 98, tensions against Newton's law on the
load, the trajectory against the model's own integrator, terminations against
the geometry that causes them.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym
from cpmmc_gym import CPMMCModel, CPMMCParams, InfeasibleConfigurationError, WorkspaceError
from cpmmc_gym.envs import CPMMCEnv
from cpmmc_gym import status as st
from cpmmc_gym.envs import layouts
from cpmmc_gym.envs import transition as tr
from cpmmc_gym.trajectory import FunctionPath, HelixPath

ACTION_SPACE_WARNING = "symmetric and normalized"  # the one documented checker warning (both checkers)


# ------------------------------------------------------------------ helpers
def plant_pd(env, omega: float = 2.0, gain_mass: float = 3000.0):
    """Deterministic PD with gravity feedforward along q_d, gains scaled to the plant.

    K_p = omega^2 I, K_d = 2 omega I with I the diagonal of M at q_d(0) for
    ``gain_mass`` (MODEL.md s. 7).  Reads only the observation and k.
    """
    u = env.unwrapped
    inertia = np.diag(u.model.mass_matrix(u.joint_reference.q[0], payload_mass=gain_mass))
    kp, kd = omega**2 * inertia, 2.0 * omega * inertia
    G = u.model.gravity_vector(u.joint_reference.q)
    lay = u.observation_structure

    def act(obs, k):
        return G[k] + kp * obs[lay["joint_error"]] + kd * obs[lay["joint_velocity_error"]]

    return act


def run_episode(env, act, seed=None, options=None, max_steps=100_000):
    """Run one episode; return (observations, rewards, infos, terminated, truncated)."""
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards, infos = [obs], [], [info]
    for _ in range(max_steps):
        obs, r, terminated, truncated, info = env.step(act(obs, info["k"]))
        observations.append(obs)
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos, terminated, truncated


def helix_eq97(t):
    """Eq. 97 (fractions restored), written out independently of the package."""
    t = np.asarray(t, dtype=float)
    return np.stack([np.sin(math.pi * t / 2) + 10.0, np.cos(math.pi * t / 2) + 5.0 / math.sin(math.pi / 3), 2.0 * t + 5.0], -1)


def helix_eq97_velocity(t):
    t = np.asarray(t, dtype=float)
    w = math.pi / 2
    return np.stack([w * np.cos(w * t), -w * np.sin(w * t), np.full_like(t, 2.0)], -1)


def disturbance_eq98(t):
    """Eq. 98 in q's order: 200 sin(5t)(1 - e^-t) [N m] on slewing, 100 sin(20 t) [N] on winches."""
    t = np.asarray(t, dtype=float)
    t1 = 200.0 * np.sin(5.0 * t) * (1.0 - np.exp(-t))
    t2 = 100.0 * np.sin(20.0 * t)
    return np.column_stack([t1, t1, t1, t2, t2, t2])


def assert_finite_step(env, obs, reward, info):
    assert obs.dtype == np.float32 and np.isfinite(obs).all()
    assert env.observation_space.contains(obs)
    assert isinstance(reward, float) and math.isfinite(reward)
    for key in ("load_error", "reward_tracking", "reward_effort", "reward_lateral", "cost",
                "constraint_tension_margin", "constraint_lateral_force"):
        assert math.isfinite(info[key]), key
    for key in ("q", "qdot", "load_position", "cable_tensions", "lateral_forces", "actuator_powers", "tau_applied"):
        assert np.isfinite(info[key]).all(), key


# ------------------------------------------------------- registration, defaults
def test_import_registers_cpmmc_v0_with_both_entry_points():
    spec = gym.spec("CPMMC-v0")
    assert spec.entry_point == "cpmmc_gym.envs.cpmmc_env:CPMMCEnv"
    assert spec.vector_entry_point == "cpmmc_gym.envs.vector_env:CPMMCVectorEnv"
    env = gym.make("CPMMC-v0")
    assert isinstance(env.unwrapped, CPMMCEnv)
    assert env.metadata["render_modes"] == ["human", "rgb_array"] and env.metadata["render_fps"] > 0


def test_default_env_is_the_papers_case_study():
    env = gym.make("CPMMC-v0").unwrapped
    s = env.setup
    assert env.dof == 6 and env.model.params.luffing == "fixed" and env.model.payload_mass == 3000.0
    assert env.action_space.shape == (6,)
    # reference: eq. 97 on the control grid t_k = k dt, over one revolution (4 s)
    t = np.arange(401) * 0.01
    np.testing.assert_allclose(env.joint_reference.t, t, atol=1e-12)
    np.testing.assert_allclose(env.joint_reference.P, helix_eq97(t), atol=1e-12)
    # repetitive disturbance: eq. 98 at every RK4 stage time (2 n_substeps half-steps per control step)
    stages = 2 * s.n_substeps
    stage_t = np.arange(stages * 400 + 1) * (0.01 / stages)
    np.testing.assert_allclose(s.disturbance_table, disturbance_eq98(stage_t), atol=1e-9)
    # initial state q(0) = IK(P_d(0)), q_dot(0) = q_d_dot(0): the load sits on the path, moving with it
    _, info = env.reset(seed=0)
    np.testing.assert_allclose(env.model.forward_kinematics(info["q"]), helix_eq97(0.0), atol=1e-9)
    np.testing.assert_allclose(env.model.load_velocity(info["q"], info["qdot"]), helix_eq97_velocity(0.0), atol=1e-9)
    # ... and the same initial state in every episode
    _, info2 = env.reset()
    np.testing.assert_array_equal(info["q"], info2["q"])
    np.testing.assert_array_equal(info["qdot"], info2["qdot"])


# ------------------------------------------------------------------ checkers
@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_gymnasium_and_sb3_checkers_pass_with_only_the_action_space_warning(luffing):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for checker in (gym_check_env, sb3_check_env):
        env = gym.make("CPMMC-v0", luffing=luffing).unwrapped
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            checker(env)
        messages = [str(w.message) for w in caught]
        # the documented, deliberate one: the action space is physical, not [-1, 1]
        assert any(ACTION_SPACE_WARNING in m for m in messages), messages
        others = [m for m in messages if ACTION_SPACE_WARNING not in m]
        assert others == [], others


# ---------------------------------------------------- spaces and observation
def test_observation_is_float32_within_finite_bounds_with_named_slices():
    env = CPMMCEnv()
    space = env.observation_space
    assert space.dtype == np.float32 and np.isfinite(space.low).all() and np.isfinite(space.high).all()
    lay = env.observation_structure
    covered = np.zeros(space.shape[0], dtype=int)
    for sl in lay.values():
        covered[sl] += 1
    assert (covered == 1).all()  # the slices partition the observation
    assert set(lay) == {"joint_error", "joint_velocity_error", "q", "qdot", "load_position_error", "load_velocity_error", "phase"}
    act = plant_pd(env)
    obs, info = env.reset(seed=1)
    for _ in range(30):
        obs, _, _, _, info = env.step(act(obs, info["k"]))
    assert space.contains(obs)
    # each slice is what its name says, computed here from info and the model
    np.testing.assert_allclose(obs[lay["q"]], info["q"], rtol=1e-6)
    np.testing.assert_allclose(obs[lay["qdot"]], info["qdot"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(obs[lay["joint_error"]], info["q_desired"] - info["q"], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(obs[lay["joint_velocity_error"]], info["qdot_desired"] - info["qdot"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(env.model.forward_kinematics(info["q"]), info["load_position"], atol=1e-9)
    np.testing.assert_allclose(obs[lay["load_position_error"]], info["load_reference"] - info["load_position"], atol=1e-6)
    P_dot = env.model.load_velocity(info["q"], info["qdot"])
    np.testing.assert_allclose(obs[lay["load_velocity_error"]], helix_eq97_velocity(info["t"]) - P_dot, atol=1e-5)
    assert obs[lay["phase"]][0] == pytest.approx(info["t"] / 4.0)
    assert info["t"] == pytest.approx(30 * 0.01) and info["k"] == 30


def test_info_forces_powers_and_reward_terms_follow_their_definitions():
    env = CPMMCEnv(reward_weights={"tracking": 1.0, "effort": 0.3, "lateral": 0.2})
    act = plant_pd(env)
    obs, info = env.reset(seed=0)
    for _ in range(40):
        q_prev, qdot_prev, k = info["q"].copy(), info["qdot"].copy(), info["k"]
        obs, reward, _, _, info = env.step(act(obs, k))
    tau = info["tau_applied"]
    dist = info["tau_disturbance"]
    np.testing.assert_allclose(dist, disturbance_eq98([k * 0.01])[0], atol=1e-9)  # disturbance at t_k
    tension = -(tau + dist)[3:6]  # MODEL.md s. 6: T_i = -tau_{l_i}, total generalized force
    np.testing.assert_allclose(info["cable_tensions"], tension, rtol=1e-12)
    np.testing.assert_allclose(info["lateral_forces"], env.model.lateral_forces(q_prev, tension), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(info["actuator_powers"], tau * qdot_prev, rtol=1e-12)
    # the min over all RK4 stage times is at most the tension at t_k
    assert info["constraint_tension_margin"] <= tension.min() + 1e-9
    assert info["constraint_lateral_force"] == pytest.approx(np.abs(info["lateral_forces"]).max())
    # reward = weighted terms (documented shapes)
    err = np.linalg.norm(info["load_reference"] - info["load_position"])
    assert info["load_error"] == pytest.approx(err, rel=1e-9)
    assert info["reward_tracking"] == pytest.approx(math.exp(-err / 0.25))
    assert info["reward_effort"] == pytest.approx(-np.mean((tau / env.setup.action_limit) ** 2))
    assert info["reward_lateral"] == pytest.approx(-np.mean(np.abs(info["lateral_forces"])) / 1000.0)
    assert reward == pytest.approx(info["reward_tracking"] + 0.3 * info["reward_effort"] + 0.2 * info["reward_lateral"])
    assert info["slack"] is False and info["cost"] == 0.0 and info["action_clipped"] is False


def test_slewing_reward_term_rewards_tracking_the_joint_reference_and_is_off_by_default():
    """r_slewing = exp(-|phi_d - phi| / slewing_tracking_scale) over the three slewing angles at the step's end."""
    from cpmmc_gym.envs import CPMMCVectorEnv

    w = {"tracking": 1.0, "effort": 0.1, "lateral": 0.1, "slewing": 0.7}
    env = CPMMCEnv(reward_weights=w, slewing_tracking_scale=0.02)
    default = CPMMCEnv()
    act = plant_pd(env)
    obs, info = env.reset(seed=0)
    obs_d, _ = default.reset(seed=0)
    for _ in range(60):
        a = act(obs, info["k"])
        obs, reward, _, _, info = env.step(a)
        obs_d, reward_d, _, _, info_d = default.step(a)
    e_slew = np.linalg.norm(info["q_desired"][:3] - info["q"][:3])
    assert e_slew > 1e-5  # PD lags: the term is not trivially 1
    assert info["reward_slewing"] == pytest.approx(math.exp(-e_slew / 0.02), rel=1e-9)
    base = info["reward_tracking"] + 0.1 * info["reward_effort"] + 0.1 * info["reward_lateral"]
    assert reward == pytest.approx(base + 0.7 * info["reward_slewing"], rel=1e-12)
    # off by default: the same states, the reward without the term
    np.testing.assert_array_equal(obs_d, obs)
    assert reward_d == pytest.approx(base, rel=1e-12)
    # the vector env reports the same term
    venv = CPMMCVectorEnv(2, reward_weights=w, slewing_tracking_scale=0.02)
    vobs, vinfo = venv.reset(seed=0)
    for _ in range(60):
        vobs, vr, _, _, vinfo = venv.step(np.stack([act(vobs[i], vinfo["k"][i]) for i in range(2)]))
    np.testing.assert_allclose(vinfo["reward_slewing"], info["reward_slewing"], rtol=1e-12)
    with pytest.raises(ValueError, match="slewing_tracking_scale"):
        CPMMCEnv(slewing_tracking_scale=0.0)
    with pytest.raises(ValueError, match="slewing"):
        CPMMCEnv(reward_weights={"slewing": -1.0})


def test_static_equilibrium_tensions_match_newton_on_the_load():
    """A still reference, no disturbance, tau = G(q0): the load stays put and the
    winches carry the load's weight as Newton's law on the load says."""
    P0 = np.array([10.0, 5.0 / math.sin(math.pi / 3), 7.0])
    still = FunctionPath(
        lambda t: np.tile(P0, (len(t), 1)), lambda t: np.zeros((len(t), 3)), lambda t: np.zeros((len(t), 3))
    )
    env = CPMMCEnv(reference=still, disturbance="none", duration=1.0)
    obs, info = env.reset(seed=0)
    G = env.model.gravity_vector(info["q"])
    for _ in range(100):
        obs, _, terminated, truncated, info = env.step(G)
    assert truncated and not terminated
    assert np.abs(info["load_position"] - P0).max() < 1e-8
    # Newton: sum_i T_i (A_i - P)/l_i = m g e_z, solved here for T
    q = info["q"]
    A = env.model.boom_tips(q)
    U = ((A - P0) / np.linalg.norm(A - P0, axis=1)[:, None]).T
    T = np.linalg.solve(U, np.array([0.0, 0.0, 3000.0 * 9.81]))
    np.testing.assert_allclose(info["cable_tensions"], T, rtol=1e-6)
    assert (T > 0).all()


def test_env_step_equals_the_models_integrator():
    """The env adds nothing to the dynamics: one step = CPMMCModel.step with the same disturbance."""
    env = CPMMCEnv()
    act = plant_pd(env)
    obs, info = env.reset(seed=0)
    for _ in range(7):
        q, qdot, k = info["q"].copy(), info["qdot"].copy(), info["k"]
        tau = act(obs, k)
        obs, _, _, _, info = env.step(tau)
    q_next, qdot_next = env.model.step(q, qdot, tau, 0.01, env.setup.n_substeps, disturbance=lambda t: disturbance_eq98([t])[0], t0=k * 0.01)
    np.testing.assert_allclose(info["q"], q_next, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(info["qdot"], qdot_next, rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ trials
def test_trial_index_and_step_counter():
    env = CPMMCEnv(duration=0.05)
    act = plant_pd(env)
    _, info = env.reset()
    assert info["trial"] == 0 and info["k"] == 0 and info["t"] == 0.0
    *_, infos, _, truncated = run_episode(env, act)
    assert truncated and [i["k"] for i in infos] == list(range(6))
    assert [i["trial"] for i in infos] == [1] * 6  # run_episode reset again: trial 1
    np.testing.assert_allclose([i["t"] for i in infos], np.arange(6) * 0.01)
    assert env.reset()[1]["trial"] == 2
    assert env.reset(seed=3)[1]["trial"] == 0  # a seeded reset starts a new experiment
    assert env.reset(options={"trial": 7})[1]["trial"] == 7
    assert env.reset()[1]["trial"] == 8 and env.trial == 8
    with pytest.raises(ValueError, match="trial"):
        env.reset(options={"trial": -1})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"foo": 1})


def test_trial_log_and_metrics_at_episode_end():
    env = CPMMCEnv(duration=0.5, terminate_on_slack=False)
    obs, rewards, infos, terminated, truncated = run_episode(env, plant_pd(env), seed=0)
    K = 50
    assert truncated and not terminated and len(rewards) == K
    assert all("trial_log" not in i for i in infos[:-1])
    log, metrics = infos[-1]["trial_log"], infos[-1]["trial_metrics"]
    shapes = {
        "t": (K + 1,), "q": (K + 1, 6), "qdot": (K + 1, 6), "q_desired": (K + 1, 6), "qdot_desired": (K + 1, 6),
        "load_position": (K + 1, 3), "load_reference": (K + 1, 3), "tau": (K, 6), "tau_disturbance": (K, 6),
        "cable_tensions": (K, 3), "lateral_forces": (K, 3), "actuator_powers": (K, 6), "slack": (K,), "reward": (K,),
    }
    for key, shape in shapes.items():
        assert log[key].shape == shape, key
    assert log["trial"] == 0 and log["payload_mass"] == 3000.0 and log["termination_reason"] is None
    # the log is the episode: per-step infos and rewards, and the load is FK of the logged joints
    np.testing.assert_array_equal(log["reward"], rewards)
    np.testing.assert_array_equal(log["q"], np.array([i["q"] for i in infos]))
    np.testing.assert_array_equal(log["tau"], np.array([i["tau_applied"] for i in infos[1:]]))
    np.testing.assert_allclose(log["load_position"], env.model.forward_kinematics(log["q"]), atol=1e-9)
    np.testing.assert_allclose(log["cable_tensions"], -(log["tau"] + log["tau_disturbance"])[:, 3:6], rtol=1e-12)
    np.testing.assert_allclose(log["actuator_powers"], log["tau"] * log["qdot"][:-1], rtol=1e-12)
    # metrics summarise the log
    err = np.linalg.norm(log["load_reference"] - log["load_position"], axis=1)
    assert metrics["max_load_error"] == pytest.approx(err.max())
    assert metrics["rms_load_error"] == pytest.approx(np.sqrt(np.mean(err**2)))
    np.testing.assert_allclose(metrics["max_joint_error"], np.abs(log["q_desired"] - log["q"]).max(0))
    np.testing.assert_allclose(metrics["max_joint_velocity_error"], np.abs(log["qdot_desired"] - log["qdot"]).max(0))
    np.testing.assert_allclose(metrics["max_lateral_force"], np.abs(log["lateral_forces"]).max(0))
    np.testing.assert_allclose(metrics["max_cable_tension"], log["cable_tensions"].max(0))
    np.testing.assert_allclose(metrics["max_power"], np.abs(log["actuator_powers"]).max(0))
    assert metrics["energy_used"] == pytest.approx(np.abs(log["actuator_powers"]).sum() * 0.01)
    assert metrics["slack_steps"] == int(log["slack"].sum())
    # the log is a copy: later trials do not change it
    q_copy = log["q"].copy()
    run_episode(env, lambda o, k: np.zeros(6))
    np.testing.assert_array_equal(log["q"], q_copy)


def test_info_arrays_are_fresh_and_read_only():
    env = CPMMCEnv(duration=0.1)
    act = plant_pd(env)
    obs, info0 = env.reset(seed=0)
    obs1, _, _, _, info1 = env.step(act(obs, 0))
    _, info_r = env.reset(seed=0)
    _, _, _, _, info1b = env.step(act(obs, 0))
    for key in ("q", "qdot", "q_desired", "load_position", "load_reference", "cable_tensions", "tau_applied"):
        for a, b in ((info0, info_r), (info1, info1b)):
            if key in a:
                assert not np.shares_memory(a[key], b[key]), key
        with pytest.raises(ValueError):
            info1[key][0] = 1.0  # read-only: a user cannot corrupt the log through info
    np.testing.assert_array_equal(info1["q"], info1b["q"])


def test_record_log_off_gives_the_same_episode_without_a_log():
    a, b = CPMMCEnv(duration=0.2), CPMMCEnv(duration=0.2, record_log=False)
    obs_a, r_a, infos_a, *_ = run_episode(a, plant_pd(a), seed=0)
    obs_b, r_b, infos_b, *_ = run_episode(b, plant_pd(b), seed=0)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(r_a, r_b)
    assert "trial_log" in infos_a[-1] and "trial_log" not in infos_b[-1]
    with pytest.raises(RuntimeError, match="record_log"):
        b.trial_log()


# --------------------------------------------------- randomness, repetition
def test_seeded_noise_is_reproducible_and_differs_between_seeds():
    kw = dict(duration=0.3, disturbance_noise_std=[500.0] * 3 + [300.0] * 3, observation_noise_std=1e-3)

    def two_trials(seed):
        env = CPMMCEnv(**kw)
        act = plant_pd(env)
        first = run_episode(env, act, seed=seed)
        second = run_episode(env, act)  # next trial: new noise, from the same seeded stream
        return first, second

    (o1, r1, i1, *_), (o2, r2, i2, *_) = two_trials(5)
    (p1, s1, j1, *_), (p2, s2, j2, *_) = two_trials(5)
    (x1, y1, z1, *_), _ = two_trials(6)
    np.testing.assert_array_equal(o1, p1)
    np.testing.assert_array_equal(r1, s1)
    np.testing.assert_array_equal(o2, p2)
    np.testing.assert_array_equal(i1[-1]["trial_log"]["tau_disturbance"], j1[-1]["trial_log"]["tau_disturbance"])
    assert not np.array_equal(o1, x1)
    assert not np.array_equal(i1[-1]["trial_log"]["tau_disturbance"], z1[-1]["trial_log"]["tau_disturbance"])
    # the noise is not repetitive: trial 1's disturbance differs from trial 0's
    assert not np.array_equal(i1[-1]["trial_log"]["tau_disturbance"], i2[-1]["trial_log"]["tau_disturbance"])
    # observation noise: the agent sees noise, info keeps the truth
    lay = CPMMCEnv().observation_structure
    assert not np.allclose(o1[-1][lay["q"]], i1[-1]["q"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(i1[-1]["trial_log"]["q"][-1], i1[-1]["q"])


def test_repetitive_disturbance_gives_identical_trials_for_identical_actions():
    env = CPMMCEnv(duration=0.5, terminate_on_slack=False)
    act = plant_pd(env)
    _, _, infos0, *_ = run_episode(env, act, seed=0)
    actions = [i["tau_applied"].copy() for i in infos0[1:]]
    _, _, infos1, *_ = run_episode(env, lambda o, k: actions[k])  # trial 1, same open-loop actions
    log0, log1 = infos0[-1]["trial_log"], infos1[-1]["trial_log"]
    assert (log0["trial"], log1["trial"]) == (0, 1)
    for key in ("q", "qdot", "load_position", "tau_disturbance", "cable_tensions", "reward"):
        np.testing.assert_array_equal(log0[key], log1[key], err_msg=key)
    assert np.abs(log0["tau_disturbance"]).max() > 50.0  # the disturbance is really there


# ------------------------------------------------------------- terminations
def _gravity(env):
    return env.model.gravity_vector(env.joint_reference.q[0])


TERMINATIONS = {
    # push the winches: the cables would have to push, T < 0
    "cable_slack": (dict(), lambda G: G + np.r_[0, 0, 0, 1e4, 1e4, 1e4]),
    # hold the load where it starts while the reference climbs away at 2 m/s
    "load_error_limit": (dict(max_load_error=0.5), lambda G: G),
    # a low, still path, the cables paid out (tension half the weight): the load falls to the ground
    "load_below_ground": (
        dict(reference=HelixPath(start_height=1.0, climb_rate=0.0), max_load_error=100.0),
        lambda G: G * np.r_[1, 1, 1, 0.5, 0.5, 0.5],
    ),
    # reel in all three cables: the load rises into the plane of the boom tips (double root)
    "singular_geometry": (dict(max_load_error=40.0), lambda G: G + np.r_[0, 0, 0, -1e5, -1e5, -1e5]),
    # reel in cable 1 only: it becomes too short to reach the other two spheres' circle
    "infeasible_geometry": (dict(max_load_error=40.0), lambda G: G + np.r_[0, 0, 0, -1e5, 0, 0]),
    # enormous winch forces (limits raised): cable speeds leave the observation bounds within a step
    "state_out_of_bounds": (
        dict(action_limits={"winch": 1e8}, max_load_error=40.0),
        lambda G: G + np.r_[0, 0, 0, -1e7, -1e7, -1e7],
    ),
    # a (finite) disturbance of 1e300 N m: the integrated state overflows
    "non_finite_state": (
        dict(disturbance=lambda t: np.column_stack([np.full((len(t), 3), 1e300), np.zeros((len(t), 3))])),
        lambda G: G,
    ),
}


@pytest.mark.parametrize("reason", sorted(TERMINATIONS))
def test_every_termination_reason_is_reachable_and_returns_finite_values(reason):
    kwargs, policy = TERMINATIONS[reason]
    env = CPMMCEnv(**kwargs)
    G = _gravity(env)
    obs, info = env.reset(seed=0)
    for _ in range(env.n_steps):
        prev = info
        obs, reward, terminated, truncated, info = env.step(policy(G))
        assert_finite_step(env, obs, reward, info)
        if terminated or truncated:
            break
    assert terminated is True and truncated is False
    assert info["termination_reason"] == reason
    log = info["trial_log"]
    assert log["termination_reason"] == reason
    for key in ("q", "qdot", "load_position", "tau", "cable_tensions", "reward"):
        assert np.isfinite(log[key]).all(), key
    m = env.model
    q, qdot = np.asarray(info["q"]), np.asarray(info["qdot"])
    if reason == "cable_slack":
        assert info["slack"] is True and info["cost"] == 1.0 and info["constraint_tension_margin"] < 0
        assert log["cable_tensions"].min() < 0
    elif reason == "load_error_limit":
        assert info["load_error"] > 0.5 and prev["load_error"] <= 0.5
    elif reason == "load_below_ground":
        assert info["load_position"][2] < 0.0 <= prev["load_position"][2]
    elif reason in ("singular_geometry", "infeasible_geometry", "non_finite_state"):
        # the step was rejected: the env reports (and logs) the last valid state, the start of the step
        np.testing.assert_array_equal(q, prev["q"])
        np.testing.assert_array_equal(log["q"][-1], prev["q"])
        np.testing.assert_allclose(m.forward_kinematics(q), info["load_position"], atol=1e-9)
        if reason == "singular_geometry":
            # the load moves toward the tips' plane fast enough to enter the singular band within a step
            A = m.boom_tips(q)
            n = np.cross(A[1] - A[0], A[2] - A[0])
            n /= np.linalg.norm(n)
            P = info["load_position"]
            gap = abs(n @ (P - A[0]))
            v_n = abs(n @ m.load_velocity(q, qdot))
            assert gap < v_n * 0.01 + m.params.singular_tolerance * q[3:6].min()
        elif reason == "infeasible_geometry":
            # one more step of reeling in cable 1 and the three spheres no longer meet
            q_next = q.copy()
            q_next[3] += qdot[3] * 0.01
            assert qdot[3] < 0
            with pytest.raises(InfeasibleConfigurationError, match="do not intersect"):
                m.forward_kinematics(q_next)
    elif reason == "state_out_of_bounds":
        lo, hi = env.observation_space.low, env.observation_space.high
        assert np.any((obs == lo) | (obs == hi))  # clipped to a bound
    with pytest.warns(UserWarning, match="reset"):
        obs2, r2, te2, tr2, _ = env.step(policy(G))
    assert (te2, tr2, r2) == (True, False, 0.0) and np.isfinite(obs2).all()


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_random_actions_never_produce_non_finite_outputs(luffing):
    """Seeded random actions over the whole action space, each held for an
    episode on top of gravity compensation (episodes end in many ways):
    always finite, always in the space."""
    env = CPMMCEnv(luffing=luffing, duration=1.0, terminate_on_slack=False, max_load_error=20.0)  # slack would end all
    env.action_space.seed(1)
    env.reset(seed=1)
    G = _gravity(env)
    reasons = []
    action = G
    for _ in range(600):
        obs, reward, terminated, truncated, info = env.step(action)
        assert_finite_step(env, obs, reward, info)
        if terminated or truncated:
            reasons.append(info["termination_reason"])
            env.reset()
            action = G + 10.0 ** env.np_random.uniform(-2, 0) * env.action_space.sample()
    assert len(reasons) >= 5 and None in reasons and set(reasons) - {None}, reasons


def test_truncation_at_the_end_of_the_trial_then_step_warns():
    env = gym.make("CPMMC-v0", duration=0.03)
    act = plant_pd(env)
    *_, infos, terminated, truncated = run_episode(env, act, seed=0)
    assert truncated is True and terminated is False and infos[-1]["termination_reason"] is None
    assert infos[-1]["k"] == 3 and "trial_metrics" in infos[-1]
    with pytest.warns(UserWarning, match="reset"):
        env.unwrapped.step(np.zeros(6))


def test_kernel_status_codes_map_to_documented_reasons():
    # Every model status maps to a documented reason.  Two sub-causes cannot be
    # reached through the env, so they are checked here on the table and the
    # kernel: collinear tips (code 2) need a line meeting three disks of radius
    # L cos(theta) - s (under 7 m for the default theta) around the vertices of a
    # triangle of height 17.3 m, i.e. 2 (L cos(theta) - s) >= 17.3 m, impossible
    # with the default fixed luffing (asserted below); a mass matrix losing definiteness (6)
    # needs a rank-deficient load Jacobian, which shows first as the load in the
    # tips' plane (3).
    s = CPMMCEnv().setup
    pr = s.params
    assert 2 * (pr.boom_length * math.cos(pr.luffing_angle) - pr.boom_foot_offset) < pr.crane_spacing * math.sqrt(3) / 2
    assert s.termination_reason(0) is None
    expected = {1: "infeasible_geometry", 2: "singular_geometry", 3: "singular_geometry", 4: "non_finite_state",
                5: "infeasible_geometry", 6: "singular_geometry", st.CABLE_SLACK: "cable_slack",
                st.LOAD_ERROR_LIMIT: "load_error_limit", st.LOAD_BELOW_GROUND: "load_below_ground",
                st.STATE_OUT_OF_BOUNDS: "state_out_of_bounds"}
    for code, reason in expected.items():
        assert s.termination_reason(code) == reason
    # the kernel passes a geometry status through, restores the state and stays finite
    env = CPMMCEnv()
    env.reset(seed=0)
    env._state[0, 3] = -1.0  # a cable of negative length: no hanging configuration
    bad = env._state.copy()
    obs = np.empty(layouts.observation_size(6), np.float32)
    row = np.empty(layouts.width(s.info_layout))
    code = tr.env_step_kernel(env._state, np.zeros(6), 0, s.disturbance_table, *env._kernel_constants, obs, row, 0.0,
                              *env._log_args)
    assert code == 1 and s.termination_reason(code) == "infeasible_geometry"
    np.testing.assert_array_equal(env._state, bad)
    assert np.isfinite(obs).all()


# ---------------------------------------------------------------- actions
def test_actions_are_clipped_to_the_limits_and_reported():
    env = CPMMCEnv()
    env.reset(seed=0)
    G = _gravity(env)
    big = G + np.r_[5e5, 0, 0, 0, 0, 0]
    _, _, _, _, info = env.step(big)
    assert info["action_clipped"] is True
    np.testing.assert_allclose(info["tau_applied"], np.r_[2e5, G[1:]])
    other = CPMMCEnv()
    other.reset(seed=0)
    _, _, _, _, info2 = other.step(np.r_[2e5, G[1:]])  # the same as sending the limit
    np.testing.assert_array_equal(info["q"], info2["q"])
    assert info2["action_clipped"] is False
    lim = CPMMCEnv(action_limits={"slewing": 1e3, "winch": 5e4})
    np.testing.assert_array_equal(lim.action_space.high, [1e3] * 3 + [5e4] * 3)


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan, 0, 0, 0, 0, 0]), "finite"),
        (np.array([0, 0, 0, np.inf, 0, 0], dtype=np.float32), "finite"),
        (np.zeros(5), r"shape \(6,\)"),
        (np.zeros((1, 6)), r"shape \(6,\)"),
        ("push", "numeric"),
        (["a"] * 6, "numeric"),
        (None, "shape|numeric"),
    ],
)
def test_bad_actions_are_rejected_and_change_nothing(action, match):
    env = CPMMCEnv()
    env.reset(seed=0)
    G = _gravity(env)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    _, _, _, _, info = env.step(G)
    ref = CPMMCEnv()
    ref.reset(seed=0)
    _, _, _, _, info_ref = ref.step(G)
    assert info["k"] == 1
    np.testing.assert_array_equal(info["q"], info_ref["q"])


def test_float32_float64_list_and_strided_actions_give_the_same_step():
    G = None
    results = []
    for convert in (lambda a: a.astype(np.float32), lambda a: a.astype(np.float32).astype(np.float64),
                    lambda a: a.astype(np.float32).tolist(), lambda a: np.repeat(a.astype(np.float32), 2)[::2]):
        env = CPMMCEnv()
        env.reset(seed=0)
        G = _gravity(env) if G is None else G
        results.append(env.step(convert(G))[0])
    for r in results[1:]:
        np.testing.assert_array_equal(results[0], r)


# ------------------------------------------------------------ bad kwargs
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(payload_mass=-3000.0), "payload_mass"),
        (dict(payload_mass=0.0), "payload_mass"),
        (dict(payload_mass=float("nan")), "payload_mass"),
        (dict(duration=1.005, dt=0.01), "multiple of dt"),
        (dict(dt=-0.01), "dt"),
        (dict(n_substeps=0), "n_substeps"),
        (dict(n_substeps=2.5), "n_substeps"),
        (dict(disturbance="wind"), "disturbance"),
        (dict(disturbance=3.0), "disturbance"),
        (dict(disturbance=lambda t: np.zeros((len(t), 5))), "shape"),
        (dict(disturbance_noise_std=-1.0), "disturbance_noise_std"),
        (dict(luffing="hydraulic"), "luffing"),
        (dict(reward_weights={"speed": 1.0}), "reward_weights"),
        (dict(reward_weights={"tracking": -1.0}), "reward_weights"),
        (dict(action_limits={"winch": -1.0}), "action_limits"),
        (dict(action_limits={"boom": 1.0}), "action_limits"),
        (dict(observation_noise_std=[0.1, 0.2]), "observation_noise_std"),
        (dict(max_load_error=0.0), "max_load_error"),
        (dict(min_tension="low"), "min_tension"),
        (dict(render_mode="ascii"), "render_mode"),
    ],
)
def test_bad_kwargs_are_rejected_with_clear_messages(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CPMMCEnv(**kwargs)


def test_unknown_kwarg_is_rejected():
    with pytest.raises(TypeError, match="payload"):
        CPMMCEnv(payload=3000.0)


def test_reference_outside_the_workspace_names_the_time():
    # climbing 10 m/s, the helix reaches the boom tips' height (L sin(theta), ~19 m) at about 1.4 s
    path = HelixPath(climb_rate=10.0)
    with pytest.raises(WorkspaceError, match=r"t = \d+\.\d+ s") as exc_info:
        CPMMCEnv(reference=path, duration=2.0)
    exc = exc_info.value
    t_bad = exc.index * 0.01
    assert f"t = {t_bad:.3f} s" in str(exc)
    model = CPMMCModel(CPMMCParams())
    model.inverse_kinematics(path.position(t_bad - 0.01))  # still reachable one step before
    with pytest.raises(WorkspaceError):
        model.inverse_kinematics(path.position(t_bad))
    # ... and it is where the load climbs to the tips' height (within the singular band's 0.05 s)
    tip_height = model.params.boom_length * math.sin(model.params.luffing_angle)
    assert abs(t_bad - (tip_height - 5.0) / 10.0) < 0.05


# ------------------------------------------------------------ 9-input model
def test_actuated_luffing_env_runs_nine_inputs():
    env = gym.make("CPMMC-v0", luffing="actuated", duration=0.5)
    u = env.unwrapped
    assert u.dof == 9 and env.action_space.shape == (9,) and env.observation_space.shape == (43,)
    np.testing.assert_array_equal(env.action_space.high[6:], [2e6] * 3)
    assert u.setup.disturbance_table.shape[1] == 9
    obs, rewards, infos, terminated, truncated = run_episode(env, plant_pd(env), seed=0)
    assert truncated and not terminated
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()
    log = infos[-1]["trial_log"]
    assert log["q"].shape == (51, 9) and log["tau"].shape == (50, 9)
    np.testing.assert_allclose(log["load_position"], u.model.forward_kinematics(log["q"]), atol=1e-9)
    # plant-scaled PD with gravity feedforward tracks to within a few cm over half a second
    assert infos[-1]["trial_metrics"]["max_load_error"] < 0.3


# ---------------------------------------------------------------- render
def test_render_rgb_array_returns_an_image():
    pytest.importorskip("matplotlib")
    env = gym.make("CPMMC-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(_gravity(env.unwrapped))
    img = env.render()
    assert isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] > 100 and img.shape[1] > 100 and img.std() > 0  # not a blank canvas
    env.close()


def test_render_without_a_mode_warns_and_returns_none():
    env = CPMMCEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_import_and_stepping_without_render_imports_neither_matplotlib_nor_torch():
    code = (
        "import sys, numpy as np, gymnasium as gym, cpmmc_gym\n"
        "env = gym.make('CPMMC-v0')\n"
        "env.reset(seed=0)\n"
        "for _ in range(3): env.step(np.zeros(6))\n"
        "venv = gym.make_vec('CPMMC-v0', num_envs=2, vectorization_mode='vector_entry_point')\n"
        "venv.reset(seed=0); venv.step(np.zeros((2, 6)))\n"
        "print(sorted(m for m in ('matplotlib', 'torch') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr


def test_params_argument_is_used_and_explicit_mass_or_luffing_override_it():
    import math

    from cpmmc_gym import CPMMCParams

    params = CPMMCParams(payload_mass=10000.0, luffing="actuated", luffing_angle=math.radians(72.0))
    env = CPMMCEnv(params=params)
    assert env.model.payload_mass == 10000.0 and env.dof == 9
    assert env.model.params.luffing_angle == params.luffing_angle
    env = CPMMCEnv(params=params, payload_mass=5000.0, luffing="fixed")
    assert env.model.payload_mass == 5000.0 and env.dof == 6
    assert env.model.params.luffing_angle == params.luffing_angle
    default = CPMMCEnv()
    assert default.model.payload_mass == 3000.0 and default.dof == 6
