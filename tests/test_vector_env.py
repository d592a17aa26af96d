"""The native vector env: one batched kernel call per step, Gymnasium NEXT_STEP
autoreset, per-env payload masses, and the same numbers as N single envs."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv
from cpmmc_gym.envs import transition as tr


def make_vec(n, **kwargs):
    return gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def pd_gains(model, reference, omega=2.0, gain_mass=3000.0):
    """Plant-scaled PD gains (K_p = omega^2 I, K_d = 2 omega I, I = diag M(q_d(0)) for gain_mass)."""
    inertia = np.diag(model.mass_matrix(reference.q[0], payload_mass=gain_mass))
    return omega**2 * inertia, 2.0 * omega * inertia


def pd_action(obs, k, G, kp, kd, lay):
    """Deterministic PD with gravity feedforward G[k] along q_d, from the observation only."""
    return G[k] + kp * obs[lay["joint_error"]] + kd * obs[lay["joint_velocity_error"]]


def test_make_vec_returns_the_native_batched_env():
    venv = make_vec(3)
    assert isinstance(venv, CPMMCVectorEnv) or isinstance(venv.unwrapped, CPMMCVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.num_envs == 3
    assert venv.action_space.shape == (3, 6) and venv.observation_space.shape == (3, 31)
    assert venv.single_observation_space == CPMMCEnv().observation_space
    obs, infos = venv.reset(seed=0)
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
    for key in ("trial", "k", "payload_mass", "load_error", "cable_tensions", "termination_reason"):
        assert key in infos and infos["_" + key].all()


def test_one_batched_kernel_call_per_step(monkeypatch):
    venv = make_vec(8)
    venv.reset(seed=0)
    calls = []
    original = tr.vector_step_kernel

    def counting(*args):
        calls.append(args[0].shape[0])
        return original(*args)

    monkeypatch.setattr(tr, "vector_step_kernel", counting)
    G = venv.model.gravity_vector(venv.joint_reference.q[0])
    for _ in range(5):
        venv.step(np.tile(G, (8, 1)))
    assert calls == [8] * 5


def test_vector_env_equals_single_envs_side_by_side_across_autoresets():
    """Different masses per env, a PD action from each env's own observation; the
    heavier loads hit load_error_limit early, the 3 t one runs to truncation, and
    all are compared step by step across several autoresets."""
    masses = np.array([3000.0, 7000.0, 10000.0, 5000.0])
    kw = dict(duration=0.5, max_load_error=0.22)
    N = len(masses)
    venv = make_vec(N, payload_masses=masses, **kw)
    singles = [CPMMCEnv(payload_mass=m, **kw) for m in masses]
    lay = venv.observation_structure
    kp, kd = pd_gains(venv.model, venv.joint_reference)
    G = [venv.model.gravity_vector(venv.joint_reference.q, payload_mass=m) for m in masses]
    np.testing.assert_allclose(G[1], singles[1].model.gravity_vector(singles[1].joint_reference.q))

    v_obs, v_info = venv.reset(seed=0)
    s_obs, s_info = zip(*(e.reset(seed=0) for e in singles))
    s_obs, s_info = list(s_obs), list(s_info)
    s_done = [False] * N
    np.testing.assert_array_equal(v_obs, np.array(s_obs))
    reasons, resets, logs = set(), 0, 0
    for _ in range(130):
        actions = np.array([pd_action(v_obs[i], v_info["k"][i], G[i], kp, kd, lay) for i in range(N)])
        v_obs, v_rew, v_term, v_trunc, v_info = venv.step(actions)
        for i, env in enumerate(singles):
            if s_done[i]:  # NEXT_STEP autoreset: this step resets env i, its action is ignored
                s_obs[i], s_info[i] = env.reset()
                rew, term, trunc = 0.0, False, False
                s_done[i] = False
                resets += 1
            else:
                a = pd_action(s_obs[i], s_info[i]["k"], G[i], kp, kd, lay)
                np.testing.assert_array_equal(a, actions[i])
                s_obs[i], rew, term, trunc, s_info[i] = env.step(a)
                s_done[i] = term or trunc
                if s_done[i]:
                    reasons.add(s_info[i]["termination_reason"])
            np.testing.assert_allclose(v_obs[i], s_obs[i], rtol=1e-6, atol=1e-9)
            assert v_rew[i] == pytest.approx(rew, rel=1e-12, abs=1e-12)
            assert (bool(v_term[i]), bool(v_trunc[i])) == (term, trunc)
            assert v_info["k"][i] == s_info[i]["k"] and v_info["trial"][i] == s_info[i]["trial"]
            assert v_info["payload_mass"][i] == masses[i]
            assert v_info["load_error"][i] == pytest.approx(s_info[i]["load_error"], rel=1e-9, abs=1e-12)
            if not (v_info["k"][i] == 0):
                np.testing.assert_allclose(v_info["cable_tensions"][i], s_info[i]["cable_tensions"], rtol=1e-9)
                assert v_info["action_clipped"][i] == s_info[i]["action_clipped"]
            assert v_info["termination_reason"][i] == s_info[i]["termination_reason"]
            # what a controller reads, under the single env's keys (desired state at the current k)
            for key in ("q", "qdot", "q_desired", "qdot_desired", "qddot_desired", "load_position", "load_reference"):
                np.testing.assert_allclose(v_info[key][i], s_info[i][key], rtol=1e-12, atol=1e-12, err_msg=key)
            if not (v_info["k"][i] == 0):
                for key in ("tau_applied", "lateral_forces", "actuator_powers", "tau_disturbance"):
                    np.testing.assert_allclose(v_info[key][i], s_info[i][key], rtol=1e-9, atol=1e-9, err_msg=key)
                for key in ("slack", "constraint_tension_margin", "constraint_lateral_force", "cost"):
                    assert v_info[key][i] == pytest.approx(s_info[i][key], rel=1e-9, abs=1e-9), key
            # the trial log and metrics arrive with the ending step, for that env only
            ended = bool(v_term[i] or v_trunc[i])
            assert bool(v_info.get("_trial_log", np.zeros(N, bool))[i]) == ended == ("trial_log" in s_info[i])
            if ended:
                logs += 1
                v_log, s_log = v_info["trial_log"][i], s_info[i]["trial_log"]
                assert set(v_log) == set(s_log) and v_log["trial"] == s_log["trial"]
                for key in s_log:
                    if isinstance(s_log[key], np.ndarray):
                        np.testing.assert_allclose(v_log[key], s_log[key], rtol=1e-9, atol=1e-9, err_msg=key)
                    else:
                        assert v_log[key] == s_log[key], key
                assert v_info["_trial_metrics"][i] and v_info["trial_metrics"][i]["steps"] == s_info[i]["trial_metrics"]["steps"]
                np.testing.assert_allclose(v_info["trial_metrics"][i]["max_load_error"],
                                           s_info[i]["trial_metrics"]["max_load_error"], rtol=1e-9)
    # the comparison really covered terminations, truncations and autoresets
    assert reasons == {None, "load_error_limit"} and resets >= 2 * N and logs >= 2 * N


def test_autoreset_is_next_step():
    venv = make_vec(2, duration=0.03)
    obs0, _ = venv.reset(seed=0)
    G = venv.model.gravity_vector(venv.joint_reference.q[0])
    A = np.tile(G, (2, 1))
    for k in range(3):
        obs, rew, term, trunc, infos = venv.step(A)
    assert trunc.all() and not term.any() and (infos["k"] == 3).all()
    kept_obs, kept_obs_copy = obs, obs.copy()
    kept_tension, kept_tension_copy = infos["cable_tensions"], infos["cable_tensions"].copy()
    # the next step resets, whatever the (finite) action: initial observation, reward 0, flags False
    obs, rew, term, trunc, infos = venv.step(np.full((2, 6), 1e9))
    np.testing.assert_array_equal(kept_obs, kept_obs_copy)  # returned data is never reused
    np.testing.assert_array_equal(kept_tension, kept_tension_copy)
    assert not np.shares_memory(obs, kept_obs)
    np.testing.assert_array_equal(obs, obs0)
    assert (rew == 0).all() and not term.any() and not trunc.any()
    assert (infos["k"] == 0).all() and (infos["trial"] == 1).all() and not infos["action_clipped"].any()
    assert (infos["cable_tensions"] == 0).all() and infos["load_error"].max() < 1e-12
    obs, rew, term, trunc, infos = venv.step(A)
    assert (infos["k"] == 1).all() and np.isfinite(rew).all() and (rew != 0).all()


@pytest.mark.parametrize("enabled", [True, False])
def test_a_trial_end_leaves_the_garbage_collector_as_it_found_it(enabled):
    """The end of a trial pauses Python's collector while it builds its logs; it restores the caller's
    setting, also when the build raises."""
    import gc

    from cpmmc_gym.envs import vector_env

    venv = make_vec(3, duration=0.02)
    venv.reset(seed=0)
    A = np.tile(venv.model.gravity_vector(venv.joint_reference.q[0]), (3, 1))
    (gc.enable if enabled else gc.disable)()
    try:
        for _ in range(2):
            *_, trunc, infos = venv.step(A)
        assert trunc.all() and infos["_trial_log"].all()
        assert gc.isenabled() is enabled
        with pytest.raises(RuntimeError, match="inside"):
            with vector_env._collector_paused():
                assert not gc.isenabled()
                raise RuntimeError("inside")
        assert gc.isenabled() is enabled
    finally:
        gc.enable()


def test_trial_indices_and_reset_options():
    venv = make_vec(3, duration=0.02)
    assert (venv.reset(seed=0)[1]["trial"] == 0).all()
    assert (venv.reset(options={"trial": 4})[1]["trial"] == 4).all()
    assert (venv.reset()[1]["trial"] == 5).all()
    assert (venv.reset(seed=1)[1]["trial"] == 0).all()
    with pytest.raises(ValueError, match="trial"):
        venv.reset(options={"trial": -2})


def test_payload_mass_range_randomises_reproducibly_and_matches_fixed_masses():
    kw = dict(duration=0.05, disturbance="none")
    venv = make_vec(6, payload_mass_range=(2000.0, 10000.0), **kw)
    _, infos = venv.reset(seed=1)
    m0 = infos["payload_mass"].copy()
    assert ((m0 >= 2000) & (m0 <= 10000)).all() and np.unique(m0).size == 6
    np.testing.assert_array_equal(m0, venv.unwrapped.payload_masses)
    again = make_vec(6, payload_mass_range=(2000.0, 10000.0), **kw)
    np.testing.assert_array_equal(again.reset(seed=1)[1]["payload_mass"], m0)
    assert not np.array_equal(again.reset(seed=2)[1]["payload_mass"], m0)
    # the drawn masses act on the plant: same as fixed per-env masses, and heavier loads sag more
    fixed = make_vec(6, payload_masses=m0, **kw)
    fixed.reset(seed=0)
    G = venv.model.gravity_vector(venv.joint_reference.q[0], payload_mass=3000.0)
    A = np.tile(G, (6, 1))
    for _ in range(5):
        o_r, *_ = venv.step(A)
        o_f, *_, i_f = fixed.step(A)
    np.testing.assert_array_equal(o_r, o_f)
    lay = venv.observation_structure
    sag = o_r[:, lay["load_position_error"]][:, 2]  # P_d - P along Z: the load falls behind the climbing path
    order = np.argsort(m0)
    assert (np.diff(sag[order]) > 0).all()  # strictly more sag for heavier loads (less lift per mass)
    # every autoreset draws the env's mass again
    for _ in range(5):
        _, _, _, trunc, infos = venv.step(A)
        if infos["k"].max() == 0:
            break
    assert not np.array_equal(infos["payload_mass"], m0)


def test_vector_noise_is_seeded_and_independent_between_envs():
    kw = dict(duration=0.05, disturbance_noise_std=500.0, observation_noise_std=1e-3)

    def run(seed):
        venv = make_vec(3, **kw)
        obs, _ = venv.reset(seed=seed)
        G = venv.model.gravity_vector(venv.joint_reference.q[0])
        out = [obs]
        for _ in range(4):
            out.append(venv.step(np.tile(G, (3, 1)))[0])
        return np.array(out)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not np.array_equal(a[-1, 0], a[-1, 1])  # each env has its own noise


@pytest.mark.parametrize(
    "actions, match",
    [
        (np.zeros((3, 6)), r"shape \(2, 6\)"),
        (np.zeros(6), r"shape \(2, 6\)"),
        (np.array([[0.0] * 6, [np.nan] + [0.0] * 5]), r"finite.*\[1\]"),
        ("push", "numeric"),
    ],
)
def test_bad_vector_actions_are_rejected(actions, match):
    venv = make_vec(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        venv.step(actions)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(num_envs=0), "num_envs"),
        (dict(num_envs=2, payload_masses=[3000.0]), "payload_masses"),
        (dict(num_envs=2, payload_masses=[3000.0, -1.0]), "payload_masses"),
        (dict(num_envs=2, payload_mass_range=(5000.0, 1000.0)), "payload_mass_range"),
        (dict(num_envs=2, payload_mass_range=(1000.0, 2000.0), payload_masses=[1.0, 2.0]), "not both"),
        (dict(num_envs=2, payload_mass=-5.0), "payload_mass"),
        (dict(num_envs=2, render_mode="rgb_array"), "render"),
    ],
)
def test_bad_vector_kwargs_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CPMMCVectorEnv(**kwargs)


def test_actuated_vector_env_matches_single():
    venv = make_vec(2, luffing="actuated", duration=0.1)
    single = CPMMCEnv(luffing="actuated", duration=0.1)
    v_obs, _ = venv.reset(seed=0)
    s_obs, _ = single.reset(seed=0)
    G = single.model.gravity_vector(single.joint_reference.q[0])
    for _ in range(10):
        v_obs, v_rew, *_ = venv.step(np.tile(G, (2, 1)))
        s_obs, s_rew, *_ = single.step(G)
        np.testing.assert_allclose(v_obs[1], s_obs, rtol=1e-6, atol=1e-9)
        assert v_rew[0] == pytest.approx(s_rew, rel=1e-12)


def test_reset_envs_restarts_the_masked_envs_now_and_cancels_their_autoreset():
    import gymnasium as gym

    venv = gym.make_vec("CPMMC-v0", num_envs=3, vectorization_mode="vector_entry_point", duration=0.03)
    u = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    obs0, _ = venv.reset(seed=0)
    hold = np.tile(u.model.gravity_vector(u.joint_reference.q[0]), (3, 1))
    for _ in range(2):
        venv.step(hold)
    assert (u.step_index == 2).all()
    obs, info = u.reset_envs(np.array([True, False, True]))
    np.testing.assert_array_equal(info["k"], [0, 2, 0])  # the reset envs' info is their new trial's start
    np.testing.assert_array_equal(info["trial"], [1, 0, 1])
    np.testing.assert_array_equal(u.step_index, [0, 2, 0])
    np.testing.assert_array_equal(u.trial_index, [1, 0, 1])
    np.testing.assert_array_equal(obs[0], obs0[0])
    _, _, _, trunc, _ = venv.step(hold)  # env 1 ends its 3-step trial; 0 and 2 go on
    np.testing.assert_array_equal(trunc, [False, True, False])
    np.testing.assert_array_equal(u.step_index, [1, 3, 1])
    with pytest.raises(ValueError, match="mask"):
        u.reset_envs(np.ones(2, dtype=bool))


def test_vector_info_has_the_controller_keys_with_shapes_and_masks():
    N = 3
    venv = make_vec(N, duration=0.05, payload_masses=[3000.0, 4000.0, 5000.0])
    np.testing.assert_array_equal(venv.payload_masses, [3000.0, 4000.0, 5000.0])
    d = venv.dof
    G = venv.model.gravity_vector(venv.joint_reference.q[0])
    shapes = {"q": (N, d), "qdot": (N, d), "q_desired": (N, d), "qdot_desired": (N, d), "qddot_desired": (N, d),
              "tau_applied": (N, d), "slack": (N,), "payload_mass": (N,), "trial": (N,), "k": (N,), "t": (N,),
              "load_error": (N,), "cable_tensions": (N, 3), "lateral_forces": (N, 3), "termination_reason": (N,)}
    _, infos = venv.reset(seed=0)
    for step in range(3):
        for key, shape in shapes.items():
            assert infos[key].shape == shape and infos["_" + key].all(), key
        assert infos["slack"].dtype == bool and infos["trial"].dtype == np.int64 and infos["k"].dtype == np.int64
        assert infos["termination_reason"].dtype == object
        np.testing.assert_array_equal(infos["q_desired"], venv.joint_reference.q[infos["k"]])
        np.testing.assert_array_equal(infos["qddot_desired"], venv.joint_reference.q_ddot[infos["k"]])
        _, _, _, _, infos = venv.step(np.tile(G, (N, 1)) * 1.01)
    np.testing.assert_allclose(infos["tau_applied"], np.tile(G, (N, 1)) * 1.01, rtol=1e-6)


def test_record_log_off_delivers_no_trial_log_and_the_same_numbers():
    runs = {}
    for record in (True, False):
        venv = make_vec(2, duration=0.03, record_log=record)
        venv.reset(seed=0)
        G = np.tile(venv.model.gravity_vector(venv.joint_reference.q[0]), (2, 1))
        out = [venv.step(G) for _ in range(3)]
        runs[record] = out
    assert "trial_log" in runs[True][-1][4] and "trial_log" not in runs[False][-1][4]
    for a, b in zip(runs[True], runs[False]):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def _vector_and_single_runs(threads: int, n_envs: int = 70, steps: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Observations of a vector env run on ``threads`` numba threads and of N single envs, side by side.

    70 envs span three kernel chunks (a partial one included); each env has
    its own payload mass and a PD action from its own observation.
    """
    import numba

    numba.set_num_threads(threads)
    masses = np.linspace(2000.0, 9000.0, n_envs)
    kw = dict(duration=steps * 0.01)  # the whole trial, no reset inside the window
    venv = CPMMCVectorEnv(num_envs=n_envs, payload_masses=masses, **kw)
    lay = venv.observation_structure
    kp, kd = pd_gains(venv.model, venv.joint_reference)
    G = venv.model.gravity_vector(venv.joint_reference.q)
    v_obs, v_info = venv.reset(seed=0)
    out_v, out_s = [v_obs], []
    for _ in range(steps):
        acts = np.array([pd_action(v_obs[i], v_info["k"][i], G, kp, kd, lay) for i in range(n_envs)])
        v_obs, *_, v_info = venv.step(acts)
        out_v.append(v_obs)
    for i in (0, 37, n_envs - 1):  # single envs in the first, a middle and the last (partial) chunk
        env = CPMMCEnv(payload_mass=masses[i], **kw)
        obs, info = env.reset(seed=0)
        rows = [obs]
        for _ in range(steps):
            obs, _, term, trunc, info = env.step(pd_action(obs, info["k"], G, kp, kd, lay))
            rows.append(obs)
        out_s.append(rows)
    return np.array(out_v), np.array(out_s)


def test_vector_env_equals_single_envs_with_1_and_2_threads():
    """The batched kernel gives every env the same numbers whatever the thread count (bitwise), and those of
    a single env.  numba fixes its thread pool at start-up, so with fewer than 2 threads available the
    2-thread run goes to a subprocess started with NUMBA_NUM_THREADS=2."""
    import numba
    import subprocess
    import sys

    runs = {1: _vector_and_single_runs(1)}
    if numba.config.NUMBA_NUM_THREADS >= 2:
        runs[2] = _vector_and_single_runs(2)
        numba.set_num_threads(1)
    else:
        import os
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "runs.npz")
            code = ("import numpy as np, tests.test_vector_env as t; v, s = t._vector_and_single_runs(2); "
                    f"np.savez({path!r}, v=v, s=s)")
            env = dict(os.environ, NUMBA_NUM_THREADS="2")
            subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=os.path.dirname(os.path.dirname(__file__)))
            data = np.load(path)
            runs[2] = (data["v"], data["s"])
    (v1, s1), (v2, s2) = runs[1], runs[2]
    np.testing.assert_array_equal(v1, v2)
    for j, i in enumerate((0, 37, v1.shape[1] - 1)):
        np.testing.assert_allclose(v1[:, i], s1[j], rtol=1e-6, atol=1e-9)
        np.testing.assert_array_equal(s1[j], s2[j])
    assert np.ptp(v1[-1], axis=0).max() > 0  # the envs really differ (masses), so a mixed-up env would show


@pytest.mark.parametrize("cable", ["rigid", "elastic"])
def test_copy_true_outputs_a_caller_keeps_are_never_overwritten_and_dropped_ones_are_reused(cable):
    """copy=True reuses the last step's output arrays only once nothing outside the env holds them."""
    env = make_vec(4, duration=0.05, cable=cable).unwrapped
    env.reset(seed=0)
    G = np.tile(env.model.gravity_vector(env.joint_reference.q[0]), (4, 1))
    env.step(G)
    obs, *_, infos = env.step(G)  # dropped at once below: the next step may write into the same arrays
    address = obs.__array_interface__["data"][0]
    del obs, infos
    obs, *_, infos = env.step(G)
    assert obs.__array_interface__["data"][0] == address  # reused (the point: memory in the caches)
    for kept in ("obs", "infos", "q view", "row view"):  # each a way a caller may keep a step's outputs
        obs, *_, infos = env.step(G)
        held = {"obs": obs, "infos": infos, "q view": infos["q"], "row view": infos["q"][1]}[kept]
        snapshot = copy.deepcopy(held)
        del obs, infos
        for _ in range(3):  # across the trial's end at k = 5 and the autoreset after it
            new_obs, *_, new_infos = env.step(G * 1.01)
            del new_obs, new_infos
        if kept == "infos":
            for key, value in held.items():
                if isinstance(value, np.ndarray) and value.dtype != object:
                    np.testing.assert_array_equal(value, snapshot[key], err_msg=key)
        else:
            np.testing.assert_array_equal(held, snapshot, err_msg=kept)
    # a wrapper that holds the last step's outputs while it steps (ResidualVectorWrapper): the set before is reused
    env.reset(seed=1)
    prev = env.step(G)
    addresses = []
    for _ in range(6):
        snapshot = prev[0].copy()
        cur = env.step(G)
        assert not np.shares_memory(cur[0], prev[0])
        np.testing.assert_array_equal(prev[0], snapshot)
        addresses.append(cur[0].__array_interface__["data"][0])
        prev = cur
    assert addresses[2:] == addresses[:2] * 2  # two sets, in turn
    # the caller owned them: a shape, a flag or a dtype it changed before dropping them is never reused
    for change in ("shape", "read-only", "dtype", "entry read-only"):
        obs, *_, infos = env.step(G)
        if change == "shape":
            obs.shape = (2, -1)
        elif change == "read-only":
            obs.flags.writeable = False
        elif change == "dtype":
            infos["q"].base.dtype = np.int64
        else:
            infos["q"].base.flags.writeable = False
        del obs, infos
        for _ in range(3):
            new_obs, *_, new_infos = env.step(G)
            assert new_obs.shape == (4, env.single_observation_space.shape[0]) and new_obs.flags.writeable, change
            assert new_infos["q"].dtype == np.float64 and new_infos["q"].flags.writeable, change
            del new_obs, new_infos


def test_copy_false_returns_the_envs_own_buffers_and_the_same_numbers():
    kw = dict(duration=0.03)
    a, b = make_vec(3, **kw), make_vec(3, copy=False, **kw)
    oa, ia = a.reset(seed=0)
    ob, ib = b.reset(seed=0)
    G = np.tile(a.model.gravity_vector(a.joint_reference.q[0]), (3, 1))
    for _ in range(5):  # across the truncation at k = 3 and the autoreset after it
        ra, rb = a.step(G), b.step(G)
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)
        for key in ("q", "cable_tensions", "load_error", "k", "termination_reason", "episode_max_load_error"):
            np.testing.assert_array_equal(ra[4][key], rb[4][key], err_msg=key)
    kept = rb[0]
    b.step(G)
    assert np.shares_memory(kept, b.step(G)[0])  # copy=False: the same buffer, overwritten by every step
    assert not np.shares_memory(ra[0], a.step(G)[0])


@pytest.mark.parametrize("cable", ["rigid", "elastic"])
def test_trial_metrics_are_the_metrics_of_their_logs_when_envs_end_apart(cable):
    """Envs that end at different steps, in groups and alone: each env's ``trial_metrics`` equal
    ``trial_metrics`` of its ``trial_log``, exactly.  The vector env summarises the rows its logs view when
    the envs that end at a step started together (one group), else the buffers; this checks both read the
    right rows."""
    from cpmmc_gym.metrics import trial_metrics

    n = 130  # more than one chunk of the step kernel: its threaded loop
    # a load per env and a tight load-error limit: envs also end early, each at its own step
    venv = make_vec(n, duration=0.2, cable=cable, payload_mass_range=(3000.0, 4000.0), max_load_error=0.02)
    u = venv.unwrapped
    venv.reset(seed=1)
    hold = np.tile(u.model.gravity_vector(u.joint_reference.q[0]), (n, 1))
    for g in range(4):  # four groups of trial phases, then env 5 alone in a fifth
        for _ in range(3):
            venv.step(hold)
        u.reset_envs(np.arange(n) % 4 == g)
    venv.step(hold)
    u.reset_envs(np.arange(n) == 5)
    seen, groups = 0, []
    for _ in range(60):
        steps = u.step_index.copy()
        _, _, term, trunc, info = venv.step(hold)
        ended = np.flatnonzero(info.get("_trial_metrics", np.zeros(n, bool)))
        assert set(ended) == set(np.flatnonzero(term | trunc))
        for i in ended:
            assert info["trial_metrics"][i] == trial_metrics(info["trial_log"][i], u.dt), i
        seen += ended.size
        if ended.size:
            groups.append(np.unique(steps[ended]).size)
    # every env ended twice or more; some steps ended one group of envs, some several
    assert seen >= 2 * n and min(groups) == 1 and max(groups) > 1
