"""The elastic-cable plant in the envs (issue 10, items 1, 3-5): chosen by name, its own state, rope
info and trial metrics, slack costed and not terminated, vector env == N single envs, accuracy."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym import CPMMCParams, ElasticCPMMCModel, ElasticState
from cpmmc_gym.controllers import PDController, RobustILC
from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv
from cpmmc_gym.runner import run_trial, run_trials

G = 9.81


def pd_gains(model, q0):
    """The rigid plant-scaled PD (omega = 2 rad/s, zeta = 1 per joint on diag M of the nominal model)."""
    inertia = np.diag(model.mass_matrix(q0))
    return 4.0 * inertia, 4.0 * inertia


def slack_policy(env, pulse=True, t0=0.5):
    """PD with inverse-dynamics-free gravity feedforward, plus a winch pay-out pulse and brake (slack, snap).

    A function of the observation and the step index only, so that two envs with different sub-steps
    each compute their own actions from their own states.
    """
    u = env.unwrapped
    lay = u.observation_structure
    q0 = u.joint_reference.q[0]
    kp, kd = pd_gains(u.model, q0)
    G_ref = u.model.gravity_vector(u.joint_reference.q)
    T0 = -G_ref[0, 3:6]

    def act(obs, k):
        t = k * u.dt
        tau = G_ref[k] + kp * obs[lay["joint_error"]] + kd * obs[lay["joint_velocity_error"]]
        if pulse:
            if t0 <= t < t0 + 0.12:
                tau[3:6] = T0 + 25e3  # pays out faster than the load falls: the ropes go slack
            elif t0 + 0.12 <= t < t0 + 0.24:
                tau[3:6] = -25e3  # brake: the ropes snap taut
        return tau

    return act


def run_policy(env, act, seed=0):
    obs, info = env.reset(seed=seed)
    infos = []
    for k in range(env.unwrapped.n_steps):
        obs, r, term, trunc, info = env.step(act(obs, k))
        infos.append(info)
        if term or trunc:
            break
    return infos


# ------------------------------------------------------------------ the plant chosen by name
def test_rigid_is_the_default_and_unchanged():
    env = CPMMCEnv()
    s = env.setup
    assert s.cable == "rigid" and not s.elastic and s.rope is None
    assert s.n_substeps == 1 and s.terminate_on_slack is True
    assert env._state.shape == (2, 6)
    assert type(env.model).__name__ == "CPMMCModel"
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(env.model.gravity_vector(env.joint_reference.q[0]))
    assert "rope_stretch" not in info and "rope_slack" not in info


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_elastic_env_starts_in_the_models_equilibrium_with_the_models_substeps(luffing):
    env = CPMMCEnv(cable="elastic", luffing=luffing)
    s = env.setup
    model = env.model
    assert isinstance(model, ElasticCPMMCModel)
    assert s.terminate_on_slack is False  # slack is costed, not terminated
    jr = env.joint_reference
    assert s.n_substeps == model.plant_substeps(env.dt, jr.q, jr.P)
    dof = model.dof
    eq, _ = model.equilibrium_state(jr.P[0], jr.P_dot[0], jr.P_ddot[0])
    env.reset(seed=0)
    np.testing.assert_allclose(env._state[0, :dof], eq.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(env._state[1, :dof], eq.qdot, rtol=0, atol=1e-12)
    np.testing.assert_allclose(env._state[0, dof:], eq.P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(env._state[1, dof:], eq.Pdot, rtol=0, atol=1e-12)


def test_reference_tension_per_kg_is_newton_on_the_load():
    """The quasi-static tension table: sum_i T_i e_i = m (P_ddot + g e_z) with the IK tips."""
    env = CPMMCEnv(cable="elastic")
    s = env.setup
    jr = env.joint_reference
    tpk = s.ref_table[:, s.ref_layout["tension_per_kg"]]
    tips = env.model.boom_tips(jr.q).reshape(-1, 3, 3)
    e = (tips - jr.P[:, None, :]) / np.linalg.norm(tips - jr.P[:, None, :], axis=2, keepdims=True)
    force = np.einsum("ni,nic->nc", tpk, e)
    np.testing.assert_allclose(force, jr.P_ddot + np.array([0, 0, G]), atol=1e-8)


def test_an_env_step_is_the_models_plant_step():
    env = CPMMCEnv(cable="elastic", disturbance="paper")
    model = env.model
    n = env.setup.n_substeps
    dof = model.dof
    obs, _ = env.reset(seed=0)
    act = slack_policy(env, pulse=False)
    state = ElasticState(env._state[0, :dof].copy(), env._state[1, :dof].copy(), env._state[0, dof:].copy(),
                         env._state[1, dof:].copy())
    for k in range(20):
        tau = act(obs, k)
        dist = env.setup.disturbance_table[2 * n * k : 2 * n * (k + 1) + 1]
        state, rep = model.plant_step(state, tau, dt=env.dt, n_substeps=n, disturbance=dist)
        obs, _, term, trunc, info = env.step(tau)
        np.testing.assert_allclose(info["q"], state.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(info["load_position"], state.P, rtol=0, atol=1e-12)
        np.testing.assert_allclose(info["cable_tensions"], rep.tension, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(info["rope_stretch"], rep.stretch, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(info["rope_slack"], rep.slack)
        np.testing.assert_allclose(info["rope_peak_tension"], rep.peak_tension, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(info["rope_snaps"], rep.snaps)


# ------------------------------------------------------------------ slack, snaps, metrics, termination
def test_slack_is_costed_not_terminated_and_snaps_are_counted():
    env = CPMMCEnv(cable="elastic", duration=2.0)
    infos = run_policy(env, slack_policy(env))
    last = infos[-1]
    assert len(infos) == env.n_steps and last["termination_reason"] is None  # ran to the end
    stretch = np.array([i["rope_stretch"] for i in infos])
    slack = np.array([i["rope_slack"] for i in infos])
    snaps = np.array([i["rope_snaps"] for i in infos])
    peak = np.array([i["rope_peak_tension"] for i in infos])
    tensions = np.array([i["cable_tensions"] for i in infos])
    cost = np.array([i["cost"] for i in infos])
    assert (tensions >= 0).all() and (peak >= tensions).all()
    np.testing.assert_array_equal(slack, stretch <= 0.0)
    np.testing.assert_array_equal(tensions[slack], 0.0)  # a slack rope carries nothing
    assert slack.all(axis=1).sum() >= 3 and snaps.sum() >= 3  # it does go slack, and snaps taut again
    # the cost is 1 exactly on the steps with a slack rope (at the end or in between: a snap)
    np.testing.assert_array_equal(cost, (slack.any(axis=1) | (snaps > 0).any(axis=1)).astype(float))
    # free fall while all three ropes stay slack: P(k+1) - 2 P(k) + P(k-1) = -g dt^2 (RK4 is exact there)
    P = np.array([i["load_position"] for i in infos])
    free = [k for k in range(1, len(infos) - 1) if slack[k - 1 : k + 2].all() and snaps[k : k + 2].sum() == 0]
    assert len(free) >= 1
    for k in free:
        np.testing.assert_allclose(P[k + 1] - 2 * P[k] + P[k - 1], [0, 0, -G * env.dt**2], atol=1e-12)
    m = last["trial_metrics"]
    log = last["trial_log"]
    np.testing.assert_array_equal(log["rope_snaps"], snaps)
    assert m["snap_events"] == snaps.sum(axis=0).tolist() and m["total_snap_events"] == int(snaps.sum())
    np.testing.assert_allclose(m["slack_duration"], slack.sum(axis=0) * env.dt)
    np.testing.assert_allclose(m["peak_dynamic_tension"], peak.max(axis=0))
    qs = log["quasi_static_tensions"]
    tpk = env.setup.ref_table[1 : env.n_steps + 1, env.setup.ref_layout["tension_per_kg"]]
    np.testing.assert_allclose(qs, tpk * 3000.0)
    np.testing.assert_allclose(m["dynamic_amplification"], peak.max(axis=0) / qs.max(axis=0))
    assert m["max_dynamic_amplification"] > 2.0  # a snap load well above what the planned motion needs


def test_terminations_on_the_elastic_plant_keep_their_reasons():
    # zero control: the winches run free and the load sinks to the ground (read from the state's P)
    env = CPMMCEnv(cable="elastic", max_load_error=100.0, disturbance="none")
    infos = run_policy(env, lambda obs, k: np.zeros(6))
    assert infos[-1]["termination_reason"] == "load_below_ground"
    assert infos[-1]["load_position"][2] < 0 and all(i["termination_reason"] is None for i in infos[:-1])
    # the load-error limit
    env = CPMMCEnv(cable="elastic", disturbance="none")
    assert run_policy(env, lambda obs, k: np.zeros(6))[-1]["termination_reason"] == "load_error_limit"
    # slack terminates when asked to
    env = CPMMCEnv(cable="elastic", terminate_on_slack=True, duration=2.0)
    infos = run_policy(env, slack_policy(env))
    assert infos[-1]["termination_reason"] == "cable_slack" and infos[-1]["cost"] == 1.0


def test_a_failing_step_keeps_the_last_valid_state():
    env = CPMMCEnv(cable="elastic")
    env.reset(seed=0)
    env._state[0, 3] = -1.0  # a negative paid-out length
    bad = env._state.copy()
    _, _, term, _, info = env.step(np.zeros(6))
    assert term and info["termination_reason"] == "infeasible_geometry"
    np.testing.assert_array_equal(env._state, bad)


# ------------------------------------------------------------------ accuracy (issue 10, item 5)
def test_default_substeps_within_1mm_of_16x_finer_through_the_env():
    env = CPMMCEnv(cable="elastic", duration=2.0)
    n = env.setup.n_substeps
    fine = CPMMCEnv(cable="elastic", duration=2.0, n_substeps=16 * n)
    a = run_policy(env, slack_policy(env))
    b = run_policy(fine, slack_policy(fine))
    assert len(a) == len(b) == env.n_steps
    m = a[-1]["trial_metrics"]
    assert m["total_snap_events"] >= 3 and max(m["slack_duration"]) >= 0.05  # slack and re-tightening
    Pa = np.array([i["load_position"] for i in a])
    Pb = np.array([i["load_position"] for i in b])
    err = np.abs(Pa - Pb).max()
    print(f"n_sub {n}: default vs 16x finer {err * 1e3:.4f} mm over {env.n_steps} steps, "
          f"{m['total_snap_events']} snaps, slack {m['slack_duration']} s")
    assert err < 1e-3


# ------------------------------------------------------------------ controllers
def test_pd_and_ilc_run_on_the_elastic_plant_and_the_ilc_learns():
    env = gym.make("CPMMC-v0", cable="elastic", duration=1.0, disable_env_checker=True)
    pd = PDController.from_env(env, gains="plant")
    r = run_trial(env, pd, seed=0)
    assert r.termination_reason is None and "snap_events" in r.metrics
    ilc = RobustILC.from_env(env, gains="plant")
    errs = [t.metrics["max_load_error"] for t in run_trials(env, ilc, 4, seed=0)]
    assert errs[0] == pytest.approx(r.metrics["max_load_error"], rel=1e-12)  # trial 0 is PD
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.5 * errs[0], errs


def assert_close_logs(a, b):
    """Two trial logs or metric dicts of the same trial: the same keys, integers and flags equal, floats to
    1e-9 (the vector env integrates a chunk of envs in vectorised code, the single env one state in scalar
    code: the same formulas, rounded differently in the last bits under fastmath regrouping, as on the rigid
    plant, tests/test_vector_env.py)."""
    assert list(a) == list(b)
    for key in b:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        if x.dtype.kind == "f" or y.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=key)
        else:
            np.testing.assert_array_equal(x, y, err_msg=key)


def test_vector_env_equals_single_envs_on_the_elastic_plant():
    masses = np.array([3000.0, 7000.0, 10000.0])
    venv = CPMMCVectorEnv(num_envs=3, cable="elastic", duration=0.5, payload_masses=masses)
    singles = [CPMMCEnv(cable="elastic", duration=0.5, payload_mass=m,
                        n_substeps=venv.setup.n_substeps) for m in masses]
    assert venv.setup.n_substeps == max(s.setup.plant_substeps(3000.0) for s in singles)
    obs_v, _ = venv.reset(seed=0)
    obs_s = [s.reset(seed=0)[0] for s in singles]
    acts = [slack_policy(s, t0=0.1) for s in singles]
    ends = 0
    snapped = False
    for k in range(2 * singles[0].n_steps + 3):  # across a NEXT_STEP autoreset
        a = np.stack([acts[i](obs_s[i], singles[i]._k if not singles[i]._done else 0) for i in range(3)])
        obs_v, r_v, term_v, trunc_v, inf_v = venv.step(a)
        for i, s in enumerate(singles):
            if s._done:
                o, inf = s.reset()
                obs_s[i] = o
                np.testing.assert_array_equal(obs_v[i], o)
                continue
            o, r, term, trunc, inf = s.step(a[i])
            obs_s[i] = o
            np.testing.assert_allclose(obs_v[i], o, rtol=1e-6, atol=1e-9)  # float32
            assert r_v[i] == pytest.approx(r, rel=1e-12, abs=1e-12)
            assert term_v[i] == term and trunc_v[i] == trunc
            for key in ("q", "load_position"):
                np.testing.assert_allclose(inf_v[key][i], inf[key], rtol=1e-12, atol=1e-12, err_msg=key)
            for key in ("cable_tensions", "rope_stretch", "rope_peak_tension", "cost"):
                np.testing.assert_allclose(inf_v[key][i], inf[key], rtol=1e-9, atol=1e-9, err_msg=key)
            for key in ("rope_snaps", "rope_slack"):  # events: exactly the same
                np.testing.assert_array_equal(inf_v[key][i], inf[key], err_msg=key)
            snapped |= bool(np.any(inf["rope_snaps"] > 0))
            if "trial_metrics" in inf:
                ends += 1
                assert inf_v["_trial_metrics"][i]
                assert_close_logs(inf_v["trial_metrics"][i], inf["trial_metrics"])
                assert_close_logs(inf_v["trial_log"][i], inf["trial_log"])
    assert ends == 6  # two trials each
    assert snapped  # the comparison covered slack ropes snapping taut
    assert venv.unwrapped.states[0].shape == (3, 6)


@pytest.mark.parametrize("name", ["pd", "ilc"])
def test_vector_env_runs_pd_and_ilc_on_the_elastic_plant_as_single_envs(name):
    kw = dict(cable="elastic", duration=0.5)
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    env = gym.make("CPMMC-v0", disable_env_checker=True, **kw)
    make = {"pd": PDController.from_env, "ilc": RobustILC.from_env}[name]
    vec = run_trials(venv, make(venv, gains="plant"), 3, seed=0)
    single = run_trials(env, make(env, gains="plant"), 3, seed=0)
    for per_env in vec:
        for a, b in zip(per_env, single):
            assert a.termination_reason is None
            assert_close_logs(a.metrics, b.metrics)
            assert_close_logs(a.log, b.log)
    if name == "ilc":
        errs = [r.metrics["max_load_error"] for r in single]
        assert errs[2] < errs[1] < errs[0], errs


# ------------------------------------------------------------------ checkers and bad input
def test_gymnasium_and_sb3_checkers_pass_on_the_elastic_plant():
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for checker in (gym_check_env, sb3_check_env):
        env = gym.make("CPMMC-v0", cable="elastic").unwrapped
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            checker(env)
        others = [str(w.message) for w in caught if "action space" not in str(w.message).lower()
                  and "[-1, 1]" not in str(w.message)]
        assert others == [], others


@pytest.mark.parametrize("cls", [CPMMCEnv, CPMMCVectorEnv])
@pytest.mark.parametrize("kwargs, match", [
    (dict(cable="steel"), r"'rigid', 'elastic'"),
    (dict(cable=3), r"cable must be one of"),
    (dict(rope_stiffness=1e7), "rope_stiffness"),  # elastic-only with the rigid plant
    (dict(cable="rigid", winch_mass=500.0), "winch_mass"),
    (dict(rope_damping=0.0), "rope_damping"),
    (dict(params=CPMMCParams(cable="elastic"), cable="rigid", rope_damping=0.1), "rope_damping"),
    (dict(cable="elastic", rope_stiffness=-1e7), "rope_stiffness"),
    (dict(cable="elastic", rope_stiffness=math.inf), "rope_stiffness"),
    (dict(cable="elastic", winch_mass=math.nan), "winch_mass"),
    (dict(cable="elastic", winch_mass=0.0), "winch_mass"),
    (dict(cable="elastic", rope_damping=-0.01), "rope_damping"),
    (dict(cable="elastic", rope_stiffness="stiff"), "rope_stiffness"),
    (dict(cable="elastic", n_substeps=0), "n_substeps"),
])
def test_bad_plant_arguments_are_rejected(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


def test_the_elastic_keywords_reach_the_plant():
    env = CPMMCEnv(cable="elastic", rope_stiffness=3.6e7, rope_damping=0.0, winch_mass=500.0)
    p = env.true_params
    assert (p.cable, p.rope_stiffness, p.rope_damping, p.winch_mass) == ("elastic", 3.6e7, 0.0, 500.0)
    np.testing.assert_array_equal(env.setup.rope, p.rope_vector())
    env2 = CPMMCEnv(params=CPMMCParams(cable="elastic", winch_mass=500.0))
    assert env2.setup.elastic and env2.true_params.winch_mass == 500.0


# ---------------------------------------------------------------- tasks on the elastic plant (issue 9)
def _quiet_task(**changes):
    from dataclasses import replace

    from cpmmc_gym.tasks import DisturbanceSpec, HelixParameters, Task

    return replace(Task(path=HelixParameters(), duration=2.0, payload_mass=3000.0,
                        disturbance=DisturbanceSpec(amplitude_scale=1.0)), **changes)


def test_a_task_stiffer_than_the_env_rope_or_per_env_ropes_in_the_vector_env_raise():
    from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv
    from cpmmc_gym.tasks import ModelError

    with pytest.raises(ValueError, match="exceeds the env's"):
        CPMMCEnv(task=_quiet_task(model_error=ModelError(rope_stiffness=2e7)), cable="elastic").reset(seed=0)
    with pytest.raises(ValueError, match="one rope for every env"):
        CPMMCVectorEnv(num_envs=1, task=_quiet_task(model_error=ModelError(rope_stiffness=1e7)),
                       cable="elastic").reset(seed=0)


def test_rope_elasticity_as_model_error_a_softer_rope_stretches_more():
    """A task's rope stiffness replaces the env's: at the static start the stretch is T / EA (Hooke), so half
    the stiffness doubles it, while the controllers' nominal (rigid) model is the same."""
    from cpmmc_gym.controllers import make_controller
    from cpmmc_gym.tasks import ModelError

    stretch = {}
    for ea in (0.9e7, 1.8e7):
        env = CPMMCEnv(task=_quiet_task(model_error=ModelError(rope_stiffness=ea)), cable="elastic",
                       rope_stiffness=1.8e7)
        obs, info = env.reset(seed=0)
        ct = make_controller("ct", env)
        ct.begin_trial(0, info, 0)
        obs, _, _, _, info = env.step(ct.act(obs, info, 0))
        stretch[ea] = np.asarray(info["rope_stretch"]).copy()
        assert env.task.model_error.rope_stiffness == ea
    # after one 10 ms step from the static start: within 3 % (the least loaded rope, at 14 % of its share,
    # moves most in the step); the same rope would give a ratio of 1
    np.testing.assert_allclose(stretch[0.9e7], 2.0 * stretch[1.8e7], rtol=0.03)
