"""The compiled, batched trial metrics (cpmmc_gym.metrics_kernel) against the plain numpy formulas.

The reference below is the straightforward numpy implementation of :func:`cpmmc_gym.metrics.trial_metrics`
and :func:`~cpmmc_gym.metrics.rope_metrics`, kept here as the independent check: every metric of the
vector env's ended envs (rigid and elastic, 6 and 9 inputs, terminated and truncated trials, slack steps,
staggered ends, tasks), of the single env and of dict logs must agree to 1e-12 relative (exactly for the
integers), with the same keys in the same order and the same types.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401  (registers the envs)
from cpmmc_gym.envs.cpmmc_env import CPMMCEnv
from cpmmc_gym.envs.vector_env import CPMMCVectorEnv
from cpmmc_gym.metrics import rope_metrics, trial_metrics


# ------------------------------------------------------------------ the numpy reference
def reference_metrics(log, dt):
    e = np.abs(log["q_desired"] - log["q"])
    ed = np.abs(log["qdot_desired"] - log["qdot"])
    load_err = np.linalg.norm(log["load_reference"] - log["load_position"], axis=1)
    power = np.abs(log["actuator_powers"])
    steps = int(log["tau"].shape[0])
    has_steps = steps > 0
    out = {
        "steps": steps,
        "max_joint_error": e.max(axis=0).tolist(),
        "max_joint_velocity_error": ed.max(axis=0).tolist(),
        "max_load_error": float(np.nanmax(load_err)),
        "rms_load_error": float(np.sqrt(np.nanmean(load_err**2))),
        "max_lateral_force": (np.abs(log["lateral_forces"]).max(axis=0) if has_steps else np.zeros(3)).tolist(),
        "max_cable_tension": (log["cable_tensions"].max(axis=0) if has_steps else np.zeros(3)).tolist(),
        "min_cable_tension": (log["cable_tensions"].min(axis=0) if has_steps else np.zeros(3)).tolist(),
        "max_power": (power.max(axis=0) if has_steps else np.zeros(e.shape[1])).tolist(),
        "energy_used": float(power.sum() * dt),
        "slack_steps": int(np.count_nonzero(log["slack"])),
    }
    if "rope_snaps" in log:
        out.update(reference_rope_metrics(log, dt))
    return out


def reference_rope_metrics(log, dt):
    stretch = np.asarray(log["rope_stretch"], dtype=float)
    snaps = np.asarray(log["rope_snaps"]).astype(np.int64)
    peak = np.asarray(log["rope_peak_tension"], dtype=float)
    qs = np.asarray(log["quasi_static_tensions"], dtype=float)
    has_steps = stretch.shape[0] > 0
    peak_max = peak.max(axis=0) if has_steps else np.zeros(3)
    qs_max = qs.max(axis=0) if has_steps else np.zeros(3)
    with np.errstate(divide="ignore", invalid="ignore"):
        daf = np.where(qs_max > 0.0, peak_max / np.where(qs_max > 0.0, qs_max, 1.0), np.nan)
    snap_events = snaps.sum(axis=0)
    return {
        "slack_duration": (np.count_nonzero(stretch <= 0.0, axis=0) * dt).tolist(),
        "snap_events": snap_events.tolist(),
        "total_snap_events": int(snap_events.sum()),
        "peak_dynamic_tension": peak_max.tolist(),
        "max_peak_dynamic_tension": float(peak_max.max()),
        "quasi_static_tension": qs_max.tolist(),
        "dynamic_amplification": daf.tolist(),
        "max_dynamic_amplification": float(np.nanmax(daf)) if np.isfinite(daf).any() else float("nan"),
    }


def assert_same_metrics(got: dict, want: dict) -> None:
    assert list(got) == list(want)
    for key, w in want.items():
        g = got[key]
        assert type(g) is type(w), key
        gs, ws = (g, w) if isinstance(w, list) else ([g], [w])
        assert len(gs) == len(ws), key
        for a, b in zip(gs, ws):
            assert type(a) is type(b), key
            if isinstance(b, int):
                assert a == b, key
            else:
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, equal_nan=True, err_msg=key)


# ------------------------------------------------------------------ vector env runs
def gravity_actions(env, n, scale):
    """Gravity compensation at the reference's start, per env times ``scale`` (n,): 1 tracks for a while,
    further from 1 drifts off (an early load-error termination)."""
    u = env.unwrapped
    G = u.model.gravity_vector(u.joint_reference.q[0])
    return np.ascontiguousarray(G[None] * scale[:, None])


def ended_trials(env, actions, n_steps, restart_at=None):
    """(log, metrics) of every trial that ends within ``n_steps`` steps; env ``i`` is restarted at step
    ``restart_at[i]`` (staggered ends)."""
    env.reset(seed=0)
    u = env.unwrapped
    out = []
    for s in range(n_steps):
        if restart_at is not None and np.any(restart_at == s):
            u.reset_envs(restart_at == s)
        _, _, term, trunc, infos = env.step(actions)
        if "trial_log" in infos:
            assert np.array_equal(infos["_trial_log"], term | trunc)
            assert np.array_equal(infos["_trial_metrics"], term | trunc)
            for i in np.flatnonzero(infos["_trial_log"]):
                out.append((bool(term[i]), infos["trial_log"][i], infos["trial_metrics"][i]))
    return out


CASES = {
    "rigid": dict(),
    "rigid_slack": dict(min_tension=1.0e9, terminate_on_slack=False),  # every step below the tension floor
    "rigid_luffing": dict(luffing="actuated"),
    "elastic": dict(cable="elastic"),
    "elastic_slack": dict(cable="elastic", min_tension=1.0e9),
    "elastic_luffing": dict(cable="elastic", luffing="actuated"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_vector_env_metrics_match_numpy(case):
    n = 6
    env = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.6,
                       payload_masses=np.linspace(2000.0, 4000.0, n), **CASES[case])
    scale = np.array([1.0, 0.0, 2.0, 3.0, 5.0, -1.0])  # 1 tracks; the others drift off or go slack: early ends
    trials = ended_trials(env, gravity_actions(env, n, scale), 150, restart_at=np.array([-1, 7, 13, -1, 3, 5]))
    dt = env.unwrapped.dt
    assert len(trials) >= 2 * n
    kinds = {(terminated, log["tau"].shape[0]) for terminated, log, _ in trials}
    assert any(t for t, _ in kinds) and any(not t for t, _ in kinds), kinds  # terminated and truncated trials
    assert len({steps for _, steps in kinds}) >= 2  # trials of different lengths
    if "slack" in case:
        assert all(m["slack_steps"] > 0 for _, _, m in trials)
    if "elastic" in case:  # slack ropes and snaps
        assert any(max(m["slack_duration"]) > 0 for _, _, m in trials)
        assert any(m["total_snap_events"] > 0 for _, _, m in trials)
    for _, log, met in trials:
        assert_same_metrics(met, reference_metrics(log, dt))
        assert_same_metrics(trial_metrics(log, dt), reference_metrics(log, dt))
        assert_same_metrics(trial_metrics(dict(log), dt), reference_metrics(dict(log), dt))


@pytest.mark.parametrize("case", ["rigid", "elastic_luffing"])
def test_metrics_of_many_trials_over_several_tiles_match_numpy(case):
    """More ended trials than one tile of the kernel holds, of different lengths within each tile, ending
    at the same and at different steps."""
    from cpmmc_gym.metrics_kernel import TILE

    n = 2 * TILE + 5
    env = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.6,
                       payload_masses=np.linspace(2000.0, 4000.0, n), **CASES[case])
    rng = np.random.default_rng(3)
    scale = np.where(rng.random(n) < 0.5, 1.0, rng.uniform(-1.0, 5.0, n))  # half track, half end early
    restart_at = np.where(rng.random(n) < 0.4, rng.integers(1, 12, n), -1)
    trials = ended_trials(env, gravity_actions(env, n, scale), 130, restart_at=restart_at)
    assert len(trials) >= n + 2 * TILE
    assert len({log["tau"].shape[0] for _, log, _ in trials}) >= 4
    for _, log, met in trials:
        assert_same_metrics(met, reference_metrics(log, env.unwrapped.dt))


@pytest.mark.parametrize("case", ["rigid", "elastic"])
def test_threaded_metrics_equal_the_serial_kernel_bit_for_bit(case):
    """The vector env's threaded kernel gives the serial kernel's metrics exactly, trials of different lengths."""
    import numba

    from cpmmc_gym.metrics import batch_metrics

    n = 12
    env = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.6,
                       payload_masses=np.linspace(2000.0, 4000.0, n), **CASES[case])
    env.reset(seed=0)
    u = env.unwrapped
    actions = gravity_actions(env, n, np.linspace(0.5, 1.5, n))
    for s in range(25):
        env.step(actions)
        if s in (5, 11):  # staggered trials: some envs restart
            u.reset_envs(np.arange(n) % 3 == s % 3)
    assert len(set(u._k.tolist())) >= 2
    envs = np.arange(n)[::-1].copy()  # row j of n_state, n_step and the masses belongs to trial envs[j]
    args = (u.setup.log_columns, u.dt, envs, u._k[envs] + 1, u._k[envs], u._log_state, u._log64, u._log32, u._ref,
            u._ref_index, u._mass[envs])
    serial = batch_metrics(*args)
    before = numba.get_num_threads()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)  # every thread (an earlier test may have set fewer)
    try:
        threaded = batch_metrics(*args, threaded=True)
    finally:
        numba.set_num_threads(before)
    assert repr(threaded) == repr(serial)  # repr: NaN entries compare equal too


def test_task_vector_env_metrics_match_numpy():
    env = gym.make_vec("CPMMCTasks-v0", num_envs=3, vectorization_mode="vector_entry_point", task="validation",
                       max_episode_steps=40)
    u = env.unwrapped
    env.reset(seed=0)
    G = np.stack([u.model.gravity_vector(u._ref[u._ref_index[i], 0, u.setup.ref_layout["q"]]) for i in range(3)])
    trials = ended_trials(env, np.ascontiguousarray(G), 90)
    assert len(trials) >= 6
    for _, log, met in trials:
        assert "task" in log
        assert_same_metrics(met, reference_metrics(log, u.dt))


def test_vector_env_logs_are_read_only_and_kept():
    """Each ended env's log is read-only, owned by nobody else: later trials leave it unchanged."""
    n = 4
    env = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.2,
                       cable="elastic")
    trials = ended_trials(env, gravity_actions(env, n, np.ones(n)), 20)
    first = [(log, {key: np.array(v, copy=True) if isinstance(v, np.ndarray) else v for key, v in log.items()})
             for _, log, _ in trials[:n]]
    ended_trials(env, gravity_actions(env, n, np.full(n, 1.3)), 45)  # more trials into the same buffers
    single = CPMMCEnv(duration=0.2, cable="elastic")
    single.reset(seed=0)
    keys = list(single.trial_log())
    for log, copy in first:
        assert list(log) == keys
        for key, v in log.items():
            if isinstance(v, np.ndarray):
                assert not v.flags.writeable, key
                np.testing.assert_array_equal(v, copy[key], err_msg=key)



def test_trials_that_all_end_together_hand_their_buffers_to_the_logs_and_reuse_them_once_dropped():
    """When every env ends at the same step the logs view the env's log buffers (no copy) and the env goes
    on in spare ones; the buffers come back into use only once no log views them.  A kept log equals
    what it held at its end after later trials, and equals the log of the same trial ended beside an env
    that did not end (then its rows are copied)."""
    import gc

    n = 5
    env = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.05,
                       payload_masses=np.linspace(2500.0, 3500.0, n))
    u = env.unwrapped
    actions = gravity_actions(env, n, np.ones(n))
    env.reset(seed=0)

    def run_trial():
        for _ in range(20):
            *_, infos = env.step(actions)
            if "trial_log" in infos:
                return infos
        raise AssertionError("no trial ended")

    first_buffer = u._log_state
    kept = run_trial()["trial_log"][2]  # trial 0: its buffers go to the logs
    kept_q = np.array(kept["q"], copy=True)
    assert np.shares_memory(kept["q"], first_buffer) and u._log_state is not first_buffer
    second_buffer = id(u._log_state)  # an id: a reference held here would keep the buffer from reuse
    run_trial()  # trial 1 into new buffers (the first ones are viewed by `kept`); its logs dropped at once
    gc.collect()
    run_trial()  # trial 2: the buffers of trial 1 are free again, trial 3 runs in them
    assert id(u._log_state) == second_buffer
    for _ in range(3):
        run_trial()
    np.testing.assert_array_equal(kept["q"], kept_q)  # later trials never wrote into a log's buffer
    assert u._log_state is not first_buffer
    # the same first trial, one env restarted meanwhile (no common end: the rows are copied)
    other = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.05,
                         payload_masses=np.linspace(2500.0, 3500.0, n))
    other.reset(seed=0)
    for k in range(20):
        if k == 2:
            other.unwrapped.reset_envs(np.arange(n) == 4)
        *_, infos = other.step(actions)
        if "trial_log" in infos:
            break
    assert infos["_trial_log"][2] and not infos["_trial_log"][4]
    copied = infos["trial_log"][2]
    assert not np.shares_memory(copied["q"], other.unwrapped._log_state)
    assert copied == kept


def test_a_log_read_only_after_later_trials_holds_its_trial_and_pickles_alone():
    """A log's arrays are made on first access (TrialLog): each env's log first read after more trials ran
    in the same buffers equals the same env's log of an identical run read at once (the envs' loads differ,
    so a log showing another env's rows fails), and pickling it sends its own trial's values, not the rows
    of every env that ended with it."""
    import pickle

    n = 64
    masses = np.linspace(2500.0, 3500.0, n)

    def first_logs():
        env = gym.make_vec("CPMMC-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=0.2,
                           payload_masses=masses)
        env.reset(seed=0)
        actions = gravity_actions(env, n, np.ones(n))
        infos = {}
        while "trial_log" not in infos:
            _, _, _, _, infos = env.step(actions)
        return env, actions, infos["trial_log"]

    _, _, now = first_logs()
    read_now = [{key: np.array(v, copy=True) for key, v in log.items()} for log in now]
    env, actions, later = first_logs()
    for _ in range(30):  # the next trial overwrites the buffers' rows
        env.step(np.zeros_like(actions))
    assert not np.array_equal(read_now[0]["q"], read_now[1]["q"])
    for log, want in zip(later, read_now):
        assert list(log) == list(want)
        for key in ("q", "tau", "cable_tensions", "slack", "reward"):
            np.testing.assert_array_equal(log[key], want[key], err_msg=key)
        assert log["trial"] == want["trial"] and log["payload_mass"] == want["payload_mass"]
    untouched = later[1]
    clone = pickle.loads(pickle.dumps(untouched))
    assert clone == untouched
    own_bytes = sum(v.nbytes for v in untouched.values() if isinstance(v, np.ndarray))
    assert len(pickle.dumps(untouched)) < 2 * own_bytes + 10_000


# ------------------------------------------------------------------ single env and dict logs
@pytest.mark.parametrize("cable", ["rigid", "elastic"])
def test_single_env_metrics_match_numpy(cable):
    env = CPMMCEnv(duration=0.3, cable=cable)
    env.reset(seed=0)
    G = env.model.gravity_vector(env.joint_reference.q[0])
    for _ in range(env.n_steps):
        _, _, term, trunc, info = env.step(G)
        if term or trunc:
            break
    assert_same_metrics(info["trial_metrics"], reference_metrics(info["trial_log"], env.dt))
    env.reset()
    empty = env.trial_log()  # steps == 0
    assert empty["tau"].shape[0] == 0
    assert_same_metrics(trial_metrics(empty, env.dt), reference_metrics(empty, env.dt))


def test_dict_log_nan_behaviour_matches_numpy():
    env = CPMMCEnv(duration=0.3, cable="elastic")
    env.reset(seed=0)
    G = env.model.gravity_vector(env.joint_reference.q[0])
    for _ in range(20):
        env.step(G)
    log = {key: (np.array(v) if isinstance(v, np.ndarray) else v) for key, v in env.trial_log().items()}
    log["load_position"][3] = np.nan  # nanmax / nanmean skip it
    log["q"][5, 1] = np.nan  # max propagates it
    log["quasi_static_tensions"][:, 2] = 0.0  # no DAF for rope 2
    log["rope_peak_tension"][4, 0] = np.nan
    # a NaN in the first row, in the middle and in the last, before and after larger and smaller values:
    # the maxima and the tension's minimum are NaN from then on, whatever follows
    log["qdot"][0, 2] = np.nan
    log["cable_tensions"][7, 1] = np.nan  # both the max and the min of cable 1
    log["lateral_forces"][-1, 0] = np.nan
    log["actuator_powers"][2, 3] = np.nan  # max_power and energy_used
    log["q"][6, 0] = 1e9  # a larger value after the NaN of column 1 and before none in column 0
    assert_same_metrics(trial_metrics(log, env.dt), reference_metrics(log, env.dt))
    assert_same_metrics(rope_metrics(log, env.dt), reference_rope_metrics(log, env.dt))
    log["load_position"][:] = np.nan  # all NaN: NaN, with numpy's warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        want = reference_metrics(log, env.dt)
    with pytest.warns(RuntimeWarning):
        got = trial_metrics(log, env.dt)
    assert caught and np.isnan(got["max_load_error"]) and np.isnan(got["rms_load_error"])
    assert_same_metrics(got, want)
    log["quasi_static_tensions"][:] = 0.0  # no DAF at all: NaN
    assert_same_metrics(rope_metrics(log, env.dt), reference_rope_metrics(log, env.dt))


def test_dict_log_of_the_wrong_shape_is_rejected():
    env = CPMMCEnv(duration=0.2)
    env.reset(seed=0)
    env.step(env.model.gravity_vector(env.joint_reference.q[0]))
    log = dict(env.trial_log())
    log["cable_tensions"] = log["cable_tensions"][:, :2]
    with pytest.raises(ValueError, match="cable_tensions"):
        trial_metrics(log, env.dt)
    log = dict(env.trial_log())
    for key in ("q", "qdot", "q_desired", "qdot_desired", "tau", "actuator_powers"):
        log[key] = log[key][:, :4]  # consistent, but no model of this package has 4 inputs
    with pytest.raises(ValueError, match=r"log\['q'\] must have 6 or 9 columns"):
        trial_metrics(log, env.dt)


def test_batch_metrics_rejects_rows_and_tables_outside_the_buffers():
    """The compiled core indexes without wrap-around or bounds checks, so batch_metrics checks every index."""
    from cpmmc_gym.metrics import batch_metrics

    env = CPMMCVectorEnv(num_envs=3, duration=0.05)
    env.reset(seed=0)
    G = np.tile(env.model.gravity_vector(env.joint_reference.q[0]), (3, 1))
    for _ in range(2):
        env.step(G)
    s, k = env.setup, np.array([2])
    args = (env._log_state, env._log64, env._log32, env._ref)
    for envs, ref_index, match in (([-1], env._ref_index, "envs must be buffer rows"),
                                   ([3], env._ref_index, "envs must be buffer rows"),
                                   ([0], np.zeros(2, dtype=np.int64), "ref_index must be"),
                                   ([1], np.array([0, -1, 0]), "ref_index must name"),
                                   ([1], np.array([0, 5, 0]), "ref_index must name")):
        with pytest.raises(ValueError, match=match):
            batch_metrics(s.log_columns, env.dt, np.array(envs), k + 1, k, *args, ref_index, np.ones(1))
    ok = batch_metrics(s.log_columns, env.dt, np.array([2]), k + 1, k, *args, env._ref_index, np.ones(1))
    assert ok[0]["steps"] == 2
