"""The robust ILC (cpmmc_gym.controllers.ilc): the paper's law, its memory, save/load, edge cases."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.controllers import PDController, ResidualController, RobustILC, linear_beta
from cpmmc_gym.runner import run_trial, run_trials


def make_env(**kw):
    kw.setdefault("duration", 0.5)
    kw.setdefault("terminate_on_slack", False)
    return gym.make("CPMMC-v0", disable_env_checker=True, **kw)


def layout(env):
    return env.unwrapped.observation_structure


@pytest.mark.parametrize("feedforward", ["gravity", "inverse_dynamics"])
@pytest.mark.parametrize("gains", ["paper", "plant"])
def test_trial0_equals_pd(gains, feedforward):
    env = make_env()
    pd = PDController.from_env(env, gains=gains, feedforward=feedforward)
    ilc = RobustILC.from_env(env, gains=gains, feedforward=feedforward)
    a = run_trial(env, pd, seed=0)
    b = run_trial(env, ilc, seed=0)
    assert b.trial == 0
    for key in ("tau", "q", "qdot", "load_position", "cable_tensions", "lateral_forces"):
        np.testing.assert_array_equal(a.log[key], b.log[key], err_msg=key)
    # trial 1 learns: it must differ
    c = run_trial(env, ilc)
    assert c.trial == 1 and not np.array_equal(c.log["tau"], a.log["tau"])


def test_law_of_trial_one():
    """T_1(k) = beta(1) (K_p0 e + K_d0 e_dot) + T_0(k) + E sgn(y_0(k)), checked step by step."""
    env = make_env(duration=0.2)
    ilc = RobustILC.from_env(env, gains="plant", beta=0.5, robust_gain=50.0, lam=2.0, action_limit=None)
    r0 = run_trial(env, ilc, seed=0)
    T0 = r0.log["tau"]
    e0 = r0.log["q_desired"] - r0.log["q"]
    ed0 = r0.log["qdot_desired"] - r0.log["qdot"]
    obs, info = env.reset()
    ilc.begin_trial(info["trial"])
    lay = layout(env)
    for k in range(5):
        tau = ilc.act(obs, info)
        e = obs[lay["joint_error"]].astype(float)
        ed = obs[lay["joint_velocity_error"]].astype(float)
        # y_0 from the float64 log; sgn agrees with the float32 observation's away from 0
        y0 = ed0[k] + 2.0 * e0[k]
        expected = 1.5 * (ilc.kp0 * e + ilc.kd0 * ed) + T0[k] + 50.0 * np.sign(y0)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-6)
        obs, _, _, _, info = env.step(tau)


def test_ilc_improves_over_trials():
    env = make_env(duration=1.0)
    ilc = RobustILC.from_env(env, gains="plant")
    errs = [r.metrics["max_load_error"] for r in run_trials(env, ilc, 4, seed=0)]
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.5 * errs[0]


def test_save_load_roundtrip_and_continue(tmp_path):
    env = make_env(duration=0.3)
    ilc = RobustILC.from_env(env, gains="plant", beta=0.3, robust_gain=[5, 6, 7, 8, 9, 10], lam=1.5)
    run_trials(env, ilc, 2, seed=0)
    path = tmp_path / "ilc.npz"
    ilc.save(path)
    env2 = make_env(duration=0.3)
    loaded = RobustILC.load(path, env2.unwrapped.model, layout(env2))
    assert loaded.trial == ilc.trial == 2
    for a, b in zip(ilc.memory(), loaded.memory()):
        np.testing.assert_array_equal(a[: len(b)], b)
    for name in ("kp0", "kd0", "robust_gain", "lam", "action_limit"):
        np.testing.assert_array_equal(getattr(ilc, name), getattr(loaded, name))
    assert loaded.beta(7) == ilc.beta(7) and loaded.feedforward.kind == ilc.feedforward.kind
    # both continue with trial 2 and stay identical
    ra = run_trial(env, ilc)
    rb = run_trials(env2, loaded, 1, start_trial=loaded.trial)[0]
    assert ra.trial == rb.trial == 2
    np.testing.assert_array_equal(ra.log["tau"], rb.log["tau"])
    np.testing.assert_array_equal(ra.log["q"], rb.log["q"])


def test_begin_trial_index_rules():
    env = make_env(duration=0.1)
    ilc = RobustILC.from_env(env, gains="plant")
    run_trials(env, ilc, 2, seed=0)
    with pytest.raises(ValueError, match="memory holds trial 1"):
        run_trial(env, ilc, options={"trial": 5})
    run_trial(env, ilc, seed=0)  # trial 0: a new experiment clears the memory
    assert ilc.trial == 1
    fresh = RobustILC.from_env(env, gains="plant")
    with pytest.raises(RuntimeError, match="begin_trial"):
        fresh.act(*env.reset(seed=0))


def test_bad_arguments():
    env = make_env(duration=0.1)
    m, lay = env.unwrapped.model, layout(env)
    with pytest.raises(ValueError, match="increase strictly"):
        RobustILC(m, 1.0, 1.0, lay, beta=lambda j: 1.0)
    with pytest.raises(ValueError, match=r"beta\(0\) must be >= 1"):
        RobustILC(m, 1.0, 1.0, lay, beta=lambda j: 0.5 + j)
    with pytest.raises(ValueError, match="increase strictly"):
        RobustILC(m, 1.0, 1.0, lay, beta=lambda j: 2.0 - 0.1 * j)
    with pytest.raises(ValueError, match="slope"):
        linear_beta(-0.1)
    with pytest.raises(ValueError, match="slope"):
        RobustILC(m, 1.0, 1.0, lay, beta=0.0)
    with pytest.raises(ValueError, match="beta"):
        RobustILC(m, 1.0, 1.0, lay, beta="fast")
    with pytest.raises(ValueError, match="calling it failed"):
        RobustILC(m, 1.0, 1.0, lay, beta=lambda: 1.0)
    with pytest.raises(ValueError, match="robust_gain"):
        RobustILC(m, 1.0, 1.0, lay, robust_gain=-1.0)
    with pytest.raises(ValueError, match="lam"):
        RobustILC(m, 1.0, 1.0, lay, lam=0.0)
    with pytest.raises(ValueError, match="kp0"):
        RobustILC(m, np.ones(4), 1.0, lay)
    with pytest.raises(ValueError, match="kd0"):
        RobustILC(m, 1.0, np.nan, lay)
    with pytest.raises(ValueError, match="feedforward"):
        RobustILC(m, 1.0, 1.0, lay, feedforward="magic")
    with pytest.raises(ValueError, match="action_limit"):
        RobustILC(m, 1.0, 1.0, lay, action_limit=0.0)
    with pytest.raises(ValueError, match="layout"):
        RobustILC(m, 1.0, 1.0, {})
    with pytest.raises(ValueError, match="gains"):
        RobustILC.from_env(env, gains="fast")


def test_save_needs_a_storable_beta(tmp_path):
    env = make_env(duration=0.1)
    custom = RobustILC.from_env(env, gains="plant", beta=lambda j: 1.0 + j * j + j)
    run_trial(env, custom, seed=0)
    custom.save(tmp_path / "c.npz")
    with pytest.raises(ValueError, match="custom beta"):
        RobustILC.load(tmp_path / "c.npz", env.unwrapped.model, layout(env))
    back = RobustILC.load(tmp_path / "c", env.unwrapped.model, layout(env), beta=lambda j: 1.0 + j * j + j)
    assert back.trial == 1
    env9 = make_env(duration=0.1, luffing="actuated")
    with pytest.raises(ValueError, match="6-input"):
        RobustILC.load(tmp_path / "c.npz", env9.unwrapped.model, layout(env9), beta=lambda j: 1.0 + j)


def test_paper_gains_exact():
    env = make_env(duration=0.1)
    ilc = RobustILC.from_paper(env.unwrapped.model, layout(env))
    np.testing.assert_array_equal(ilc.kp0, [3000, 3000, 3000, 1500, 1500, 1500])
    np.testing.assert_array_equal(ilc.kp0, 2 * ilc.kd0)
    assert ilc.beta(0) == 1.0 and ilc.beta(5) == pytest.approx(2.0)
    np.testing.assert_array_equal(ilc.lam, np.ones(6))


def test_nine_inputs():
    env = make_env(duration=0.3, luffing="actuated")
    for gains in ("paper", "plant"):
        ilc = RobustILC.from_env(env, gains=gains)
        pd = PDController.from_env(env, gains=gains)
        assert ilc.dof == 9 and ilc.kp0.shape == (9,)
        res = run_trials(env, ilc, 3, seed=0)
        assert all(r.termination_reason is None and r.log["tau"].shape == (30, 9) for r in res)
        np.testing.assert_array_equal(res[0].log["tau"], run_trial(env, pd, seed=0).log["tau"])
    errs = [r.metrics["max_load_error"] for r in res]
    assert errs[2] < errs[0]


def test_terminated_trial_keeps_older_memory_beyond():
    long_env = make_env(duration=0.5)
    ilc = RobustILC.from_env(long_env, gains="plant")
    r0 = run_trial(long_env, ilc, seed=0)
    T_before, _, known = ilc.memory()
    assert known[:50].all()
    np.testing.assert_array_equal(T_before[:50], r0.log["tau"])
    # the same task with a tight error bound: trial 1 ends early
    short_env = make_env(duration=0.5, max_load_error=0.002)
    r1 = run_trial(short_env, ilc, options={"trial": 1})
    assert r1.termination_reason == "load_error_limit"
    n = r1.log["tau"].shape[0]
    assert 0 < n < 50
    T_after, _, known = ilc.memory()
    assert ilc.trial == 2 and known[:50].all()
    np.testing.assert_array_equal(T_after[:n], r1.log["tau"])  # the steps executed: trial 1's commands
    np.testing.assert_array_equal(T_after[n:50], T_before[n:50])  # beyond: trial 0's memory, untouched


def test_memory_is_the_ilc_command_not_the_residual_sum():
    env = make_env(duration=0.2)
    ilc = RobustILC.from_env(env, gains="plant")

    class Constant:
        def predict(self, obs, deterministic=True):
            return np.full(6, 0.25, dtype=np.float32), None

    rc = ResidualController(ilc, Constant(), dof=6)
    res = run_trial(env, rc, seed=0)
    T, _, _ = ilc.memory()
    assert not np.allclose(T[:20], res.log["tau"])
    np.testing.assert_allclose(T[:20] + 0.25 * rc.scale, res.log["tau"])


def test_memory_stores_the_clipped_command():
    env = make_env(duration=0.2)
    lim = np.full(6, 5.0e3)
    ilc = RobustILC.from_env(env, gains="plant", action_limit=lim)
    res = run_trial(env, ilc, seed=0)
    T, _, _ = ilc.memory()
    assert np.abs(res.log["tau"]).max() <= 5.0e3
    np.testing.assert_array_equal(T[:20], res.log["tau"])
    assert (np.abs(T[:20]) == 5.0e3).any()  # the limit was active


def test_frozen_ilc_replays_without_learning():
    env = make_env(duration=0.2)
    ilc = RobustILC.from_env(env, gains="plant")
    run_trials(env, ilc, 2, seed=0)
    before = ilc.memory()
    ilc.frozen = True
    a = run_trial(env, ilc, seed=0)  # trial 0 in the env: a frozen ILC keeps its memory
    b = run_trial(env, ilc)
    assert ilc.trial == 2
    for x, y in zip(before, ilc.memory()):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.log["tau"], b.log["tau"])


def _saved(tmp_path, mass=3000.0):
    env = make_env(payload_mass=mass)
    ilc = RobustILC.from_env(env)
    run_trials(env, ilc, 2, seed=0)
    path = tmp_path / "mem.npz"
    ilc.save(path)
    return env, path


def test_load_rejects_corrupt_foreign_and_non_finite_files_naming_the_path(tmp_path):
    env, good = _saved(tmp_path)
    u = env.unwrapped
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(good.read_bytes()[:200])
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, something=np.zeros(3))
    text = tmp_path / "text.npz"
    text.write_text("not a zip file")
    for path in (corrupt, foreign, text):
        with pytest.raises(ValueError, match=str(path.name)):
            RobustILC.load(path, u.model, u.observation_structure)
    z = dict(np.load(good))
    z["T_prev"][5, 2] = np.nan
    nan = tmp_path / "nan.npz"
    np.savez(nan, **z)
    with pytest.raises(ValueError, match="nan.npz.*T_prev.*non-finite"):
        RobustILC.load(nan, u.model, u.observation_structure)
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        RobustILC.load(tmp_path / "missing.npz", u.model, u.observation_structure)


def test_load_checks_the_payload_the_memory_was_learnt_with(tmp_path):
    env3, path = _saved(tmp_path, mass=3000.0)
    env10 = make_env(payload_mass=10000.0)
    u = env10.unwrapped
    with pytest.raises(ValueError, match="payload_mass=3000.0 kg.*10000.0 kg"):
        RobustILC.load(path, u.model, u.observation_structure)
    ilc = RobustILC.load(path, u.model, u.observation_structure, allow_payload_mismatch=True, frozen=True)
    assert ilc.memory_payload_mass == 3000.0
    run_trial(env10, ilc, seed=0)  # replays the 3 t memory on 10 t, as asked
    # a vector env whose loads differ from the memory's is caught at begin_trial
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        payload_masses=[3000.0, 7000.0], duration=0.5, terminate_on_slack=False)
    strict = RobustILC.load(path, env3.unwrapped.model, env3.unwrapped.observation_structure, frozen=True)
    with pytest.raises(ValueError, match="7000.0 kg"):
        run_trials(venv, strict, 1, seed=0)


def test_one_memory_per_env_in_the_vector_runner_equals_separate_single_env_ilcs():
    masses = [3000.0, 7000.0]
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", payload_masses=masses,
                        duration=0.5, terminate_on_slack=False)
    ilc = RobustILC.from_env(venv)
    results = run_trials(venv, ilc, 3, seed=0)
    for i, m in enumerate(masses):
        env = make_env(payload_mass=m)
        single = run_trials(env, RobustILC.from_env(env), 3, seed=0)
        for j in range(3):
            np.testing.assert_allclose(results[i][j].log["tau"], single[j].log["tau"], rtol=1e-12, atol=1e-8)
        T_vec, _, known_vec = ilc.memory(i)
        assert ilc.next_trial(i) == 3 and known_vec[:50].all()
