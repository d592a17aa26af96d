"""The envs' public contract: explicit signatures, status codes and layouts in one place each,
input types and messages, names, and the trial log under Gymnasium's wrappers and vector modes."""

from __future__ import annotations

import ast
import inspect
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym
from cpmmc_gym import WorkspaceError, dynamics, kinematics, status
from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv, layouts
from cpmmc_gym.envs.trial import TrialSetup
from cpmmc_gym.metrics import trial_metrics
from cpmmc_gym.trajectory import FunctionPath, HelixPath, JointReference

SHORT = dict(duration=0.2)  # 20 control steps


def gravity_hold(env) -> np.ndarray:
    u = env.unwrapped
    return u.model.gravity_vector(u.joint_reference.q[0]).astype(np.float32)


# ---------------------------------------------------------------- signatures
def argument_table(doc: str) -> dict[str, str]:
    """The Arguments table of a docstring: parameter name -> its Default cell."""
    section = doc[doc.index("## Arguments"):]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\s*\| `(\w+)` \|([^|]*)\|([^|]*)\|", line)
        if m:
            rows[m.group(1)] = m.group(3).strip()
    return rows


def default_of_cell(cell: str):
    """The Python value a Default cell names: its first token, e.g. ``None (3000.0)`` -> None."""
    head = cell.split(" (")[0].strip().strip("`")
    return ast.literal_eval(head)


@pytest.mark.parametrize("cls", [CPMMCEnv, CPMMCVectorEnv])
def test_docstring_argument_table_equals_the_signature(cls):
    sig = inspect.signature(cls.__init__)
    params = [p for p in sig.parameters.values() if p.name != "self"]
    assert all(p.kind is p.POSITIONAL_OR_KEYWORD for p in params)  # no **kwargs, no *args
    table = argument_table(cls.__doc__)
    assert list(table) == [p.name for p in params]
    for p in params:
        assert default_of_cell(table[p.name]) == p.default, p.name
        assert p.annotation is not inspect.Parameter.empty, p.name


@pytest.mark.parametrize("cls", [CPMMCEnv, CPMMCVectorEnv])
def test_env_defaults_are_the_trial_setups(cls):
    sig = inspect.signature(cls.__init__).parameters
    setup = inspect.signature(TrialSetup).parameters
    for name, p in setup.items():
        assert sig[name].default == p.default, name


# ---------------------------------------------------------------- status and layouts
def test_every_status_code_is_defined_once_and_reexported():
    for name in ("OK", "NO_INTERSECTION", "COLLINEAR_TIPS", "LOAD_IN_TIP_PLANE", "NON_FINITE", "OUTSIDE_WORKSPACE"):
        assert getattr(kinematics, name) == getattr(status, name)
    assert dynamics.SINGULAR_MASS_MATRIX == status.SINGULAR_MASS_MATRIX
    codes = [s.code for s in status.STATUSES]
    assert len(codes) == len(set(codes))
    assert cpmmc_gym.status_message is status.status_message
    for s in status.STATUSES:
        assert status.status_message(s.code) == s.message
        assert status.termination_reason(s.code) == s.termination_reason
        if s.termination_reason is not None:
            assert f'"{s.termination_reason}"' in CPMMCEnv.__doc__  # every reason is documented
    model_failures = {s.code for s in status.STATUSES if status.is_model_failure(s.code)}
    assert model_failures == set(range(1, 7))


@pytest.mark.parametrize("dof", [6, 9])
def test_layouts_partition_their_arrays_and_the_kernel_views_agree(dof):
    cases = [
        (layouts.observation_layout, layouts.observation_views, layouts.OBSERVATION_FIELDS),
        (layouts.reference_layout, layouts.reference_views, layouts.REFERENCE_FIELDS),
        (layouts.step_record_layout, layouts.step_record_views, layouts.STEP_RECORD_FIELDS),
        (layouts.state_record_layout, layouts.state_record_views, layouts.STATE_RECORD_FIELDS),
    ]
    for layout_of, views_of, names in cases:
        lay = layout_of(dof)
        assert tuple(lay) == names
        n = layouts.width(lay)
        covered = np.zeros(n, dtype=int)
        for sl in lay.values():
            covered[sl] += 1
        assert (covered == 1).all()
        a = np.arange(float(n))
        for name, view in zip(names, views_of(a, dof)):
            np.testing.assert_array_equal(view, a[lay[name]])
    assert layouts.observation_size(dof) == 4 * dof + 7
    assert layouts.width(layouts.step_record_layout(dof))  == 3 * dof + 6 + layouts.N_SCALARS
    assert len(set(layouts.STEP_SCALARS)) == layouts.N_SCALARS and len(set(layouts.TASK_SETTINGS)) == layouts.N_SETTINGS


def test_observation_size_is_the_spaces_and_the_structures():
    for luffing in ("fixed", "actuated"):
        env = CPMMCEnv(luffing=luffing, **SHORT)
        n = layouts.observation_size(env.dof)
        assert env.observation_space.shape == (n,)
        assert max(s.stop for s in env.observation_structure.values()) == n


# ---------------------------------------------------------------- types
@pytest.mark.parametrize("kwargs, match", [
    (dict(terminate_on_slack="no"), "terminate_on_slack must be True or False"),
    (dict(terminate_on_slack=0), "terminate_on_slack must be True or False"),
    (dict(record_log="no"), "record_log must be True or False"),
    (dict(payload_mass=True), "payload_mass must be a finite number"),
    (dict(n_substeps=True), "n_substeps must be an integer"),
    (dict(reward_weights=[1, 0.1, 0.1]), "reward_weights must be a dict with keys among"),
])
@pytest.mark.parametrize("cls", [CPMMCEnv, CPMMCVectorEnv])
def test_bad_argument_types_are_rejected(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs, **SHORT)


def test_numpy_scalars_are_accepted_where_numbers_are():
    kw = dict(reward_weights={"tracking": np.float32(1.0), "effort": np.float64(0.1), "lateral": np.int64(0)},
              min_tension=np.float32(10.0), terminate_on_slack=np.bool_(False), record_log=np.bool_(True),
              payload_mass=np.float32(3000.0), n_substeps=np.int32(2), **SHORT)
    env = CPMMCEnv(**kw)
    assert env.setup.reward_weights == {"tracking": 1.0, "effort": pytest.approx(0.1), "lateral": 0.0, "slewing": 0.0}
    assert env.setup.min_tension == 10.0 and env.setup.terminate_on_slack is False and env.record_log is True
    CPMMCVectorEnv(num_envs=2, **kw)


@pytest.mark.parametrize("make_bad", [
    lambda a: a.astype(np.complex128),
    lambda a: np.ma.masked_array(a, mask=np.zeros(a.shape, bool)),
    lambda a: np.array([*a[:-1], "1.0"], dtype=object),
    lambda a: a.astype(object).tolist()[:-1] + ["1.0"],
    lambda a: np.ones(a.shape, dtype=bool),
])
def test_non_real_actions_are_rejected_by_both_envs(make_bad):
    env = CPMMCEnv(**SHORT)
    env.reset(seed=0)
    a = gravity_hold(env)
    with pytest.raises(ValueError, match="action must be a real numeric array"):
        env.step(make_bad(a))
    assert env.unwrapped._k == 0
    venv = CPMMCVectorEnv(num_envs=2, **SHORT)
    venv.reset(seed=0)
    batch = np.stack([a, a])
    bad = make_bad(batch) if not isinstance(make_bad(a), list) else [make_bad(a), make_bad(a)]
    with pytest.raises(ValueError, match="actions must be a real numeric array"):
        venv.step(bad)
    assert (venv.step_index == 0).all()


# ---------------------------------------------------------------- trial index
@pytest.mark.parametrize("trial", [2**63, 10**30, 2**62, -1])
def test_trial_index_beyond_the_limit_is_rejected_by_both_envs(trial):
    for env in (CPMMCEnv(**SHORT), CPMMCVectorEnv(num_envs=2, **SHORT)):
        with pytest.raises(ValueError, match=r"\[0, 2\*\*62\)"):
            env.reset(options={"trial": trial})


def test_largest_trial_index_is_accepted_and_counted_alike():
    j = 2**62 - 2
    env = CPMMCEnv(**SHORT)
    venv = CPMMCVectorEnv(num_envs=2, **SHORT)
    assert env.reset(options={"trial": j})[1]["trial"] == j
    assert (venv.reset(options={"trial": j})[1]["trial"] == j).all()
    assert env.reset()[1]["trial"] == j + 1


@pytest.mark.parametrize("options", ["trial", ["trial"], 3])
def test_reset_options_that_are_not_a_dict_get_a_clear_message(options):
    for env in (CPMMCEnv(**SHORT), CPMMCVectorEnv(num_envs=1, **SHORT)):
        with pytest.raises(ValueError, match="reset options must be a dict such as"):
            env.reset(options=options)


# ---------------------------------------------------------------- messages
def test_a_path_returning_nan_names_the_time_and_coordinate():
    def position(t):
        P = HelixPath().position(t)
        P[t > 0.1, 2] = np.nan
        return P

    h = HelixPath()
    path = FunctionPath(position, h.velocity, h.acceleration)
    with pytest.raises(ValueError, match=r"path\.position\(t\) must return finite values: got nan at t = 0\.11 s "
                                         r"\(time index 11, coordinate Z\), 10 non-finite time"):
        CPMMCEnv(reference=path, **SHORT)


def test_wrong_shape_from_a_path_is_reported_as_a_shape():
    h = HelixPath()
    path = FunctionPath(lambda t: h.position(t)[:, :2], h.velocity, h.acceleration)
    with pytest.raises(ValueError, match=r"must return an array of shape \(21, 3\), got \(21, 2\)"):
        CPMMCEnv(reference=path, **SHORT)


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_a_target_far_outside_the_workspace_is_reported_as_such(luffing):
    model = CPMMCEnv(luffing=luffing, **SHORT).model
    with pytest.raises(WorkspaceError, match=r"inverse_kinematics\(P\): target outside the workspace"):
        model.inverse_kinematics([1000.0, 0.0, 5.0])


# ---------------------------------------------------------------- names
def test_observation_slice_and_info_scalar_have_distinct_names():
    env = CPMMCEnv(**SHORT)
    obs, info = env.reset(seed=0)
    obs, *_, info = env.step(gravity_hold(env))
    lay = env.observation_structure
    assert "load_error" not in lay
    e = obs[lay["load_position_error"]]
    np.testing.assert_allclose(e, info["load_reference"] - info["load_position"], atol=1e-5)
    assert np.isscalar(info["load_error"]) and info["load_error"] == pytest.approx(np.linalg.norm(e), rel=1e-5)


def test_reference_path_and_joint_reference_are_distinct_attributes():
    path = HelixPath(radius=0.5)
    env = CPMMCEnv(reference=path, **SHORT)
    assert env.reference_path is path
    assert isinstance(env.joint_reference, JointReference)
    np.testing.assert_allclose(env.joint_reference.P, path.position(env.joint_reference.t))
    with pytest.warns(DeprecationWarning, match="joint_reference"):
        assert env.reference is env.joint_reference
    venv = CPMMCVectorEnv(num_envs=1, reference=path, **SHORT)
    assert venv.reference_path is path and isinstance(venv.joint_reference, JointReference)


# ---------------------------------------------------------------- order
def test_step_before_reset_raises():
    env = CPMMCEnv(**SHORT)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(6, np.float32))


def test_step_after_the_end_warns_and_does_nothing():
    env = CPMMCEnv(**SHORT)
    env.reset(seed=0)
    a = gravity_hold(env)
    for _ in range(20):
        out = env.step(a)
    assert out[3]
    with pytest.warns(UserWarning, match="already returned terminated = True or truncated = True"):
        obs, r, term, trunc, info = env.step(a)
    assert (r, term, trunc) == (0.0, False, True) and env.unwrapped._k == 20


# ---------------------------------------------------------------- reward claim
def test_the_lateral_term_is_unbounded_and_the_docstring_says_when_ending_early_pays():
    # Slewing crane 1 off the load's heading turns its cable out of the boom plane.  With a
    # small force scale one step's reward is then negative: ending earlier would pay.
    env = CPMMCEnv(lateral_scale=0.01, **SHORT)
    env.reset(seed=0)
    a = gravity_hold(env)
    a[0] += 2.0e4
    for _ in range(10):
        _, reward, term, _, info = env.step(a)
        assert not term
    f = np.abs(info["lateral_forces"]).mean()
    assert f > 1.0 and info["reward_lateral"] == pytest.approx(-f / 0.01)
    assert reward < 0.0
    doc = " ".join(CPMMCEnv.__doc__.split())
    assert "cannot earn more by ending early" not in doc
    assert "the lateral term is unbounded below" in doc


def test_trial_metrics_keys_and_n_steps_are_documented():
    env = CPMMCEnv(**SHORT)
    env.reset(seed=0)
    for _ in range(3):
        *_, info = env.step(gravity_hold(env))
    doc = CPMMCEnv.__doc__
    for key in trial_metrics(env.trial_log(), env.dt):
        assert f"``{key}``" in doc, key
    assert "``env.n_steps``" in doc and env.n_steps == 20


# ---------------------------------------------------------------- TimeLimit and vector modes
def test_time_limit_truncation_delivers_the_trial_log():
    env = gym.make("CPMMC-v0", max_episode_steps=50)
    env.reset(seed=0)
    a = gravity_hold(env)
    for k in range(1, 51):
        _, _, term, trunc, info = env.step(a)
        assert not term
        assert trunc == (k == 50) and (("trial_log" in info) == (k == 50))
    log, metrics = info["trial_log"], info["trial_metrics"]
    assert log["q"].shape == (51, 6) and log["tau"].shape == (50, 6) and metrics["steps"] == 50
    assert metrics == trial_metrics(log, env.unwrapped.dt)
    assert log == env.unwrapped.trial_log()
    # stepping on past the wrapper's limit (without reset) logs nothing more until the trial's end
    for _ in range(5):
        assert "trial_log" not in env.step(a)[4]
    # a plain env (no TimeLimit) still ends, and logs, at duration
    plain = CPMMCEnv(**SHORT)
    plain.reset(seed=0)
    for k in range(1, 21):
        *_, info = plain.step(a)
        assert ("trial_log" in info) == (k == 20)


def test_make_vec_vector_entry_point_accepts_max_episode_steps():
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=50)
    venv.reset(seed=0)
    a = np.tile(gravity_hold(venv), (2, 1))
    for k in range(1, 51):
        _, _, term, trunc, infos = venv.step(a)
        assert not term.any() and trunc.all() == (k == 50)
    assert infos["_trial_log"].all() and infos["trial_log"][0]["q"].shape == (51, 6)
    _, rewards, term, trunc, infos = venv.step(a)  # NEXT_STEP autoreset
    assert (infos["k"] == 0).all() and not trunc.any() and not infos.get("_trial_log", np.zeros(2, bool)).any()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_gymnasium_vector_modes_carry_trial_logs_of_different_lengths_ending_together(mode):
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode=mode, duration=0.2)
    try:
        venv.reset(seed=0)
        hold = gravity_hold(gym.make("CPMMC-v0", duration=0.2))
        both = np.stack([hold, hold])
        for _ in range(3):
            venv.step(both)
        venv.reset(options={"reset_mask": np.array([True, False])})  # env 0 restarts: 3 steps behind env 1
        for _ in range(16):
            venv.step(both)
        slack = both.copy()
        slack[0, 3] = 2.0e5  # winch pays out: tension -tau_l < 0, the cable goes slack
        _, _, term, trunc, infos = venv.step(slack)
        assert term.tolist() == [True, False] and trunc.tolist() == [False, True]
        assert infos["_trial_log"].tolist() == [True, True]
        logs = infos["trial_log"]
        assert logs[0]["termination_reason"] == "cable_slack" and logs[1]["termination_reason"] is None
        assert logs[0]["q"].shape == (18, 6) and logs[1]["q"].shape == (21, 6)
        assert infos["trial_metrics"]["steps"].tolist() == [17, 20]
    finally:
        venv.close()
