"""Unmodelled actuator effects (docs/model.md s. 13): first-order lag and friction, batched over N envs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cpmmc_gym.actuators import ActuatorDynamics, ActuatorState

DT = 0.01


def _state(dyn: ActuatorDynamics, dof: int = 6, n: int = 1) -> ActuatorState:
    s = ActuatorState(dof, n, DT)
    s.configure(np.arange(n), dyn)
    s.reset(np.arange(n))
    return s


# ---------------------------------------------------------------- identity


@pytest.mark.parametrize("dof", [6, 9])
def test_identity_returns_command_exactly(dof):
    rng = np.random.default_rng(0)
    s = ActuatorState(dof, 4, DT)
    assert not s.active
    s.configure([0, 1, 2, 3], ActuatorDynamics())
    assert not s.active
    for _ in range(3):
        u = rng.normal(scale=1e4, size=(4, dof))
        v = rng.normal(size=(4, dof))
        out = s.apply(u, v)
        assert out.dtype == np.float64
        np.testing.assert_array_equal(out, u)
        assert out is not u


def test_is_identity_and_active():
    assert ActuatorDynamics().is_identity
    assert ActuatorDynamics(friction_velocity=0.5).is_identity
    assert not ActuatorDynamics(cylinder_lag=0.1).is_identity
    s = ActuatorState(6, 2, DT)
    s.configure(0, ActuatorDynamics(cylinder_lag=0.1))  # no cylinders in the 6-input model
    assert not s.active
    s.configure(1, ActuatorDynamics(winch_viscous_friction=10.0))
    assert s.active
    s.configure(1, ActuatorDynamics())
    assert not s.active
    s9 = ActuatorState(9, 1, DT)
    s9.configure(0, ActuatorDynamics(cylinder_lag=0.1))
    assert s9.active


# ---------------------------------------------------------------- lag


@pytest.mark.parametrize("T", [0.005, 0.05, 0.8])
def test_lag_step_response_end_states(T):
    s = _state(ActuatorDynamics(slewing_lag=T, winch_lag=T, cylinder_lag=T), dof=9)
    u0 = np.linspace(-5e3, 5e3, 9)[None, :]
    u1 = np.linspace(2e3, -1e3, 9)[None, :]
    first = s.apply(u0, np.zeros((1, 9)))  # steady-state start: tau = u0 on this step
    np.testing.assert_array_equal(first, u0)
    np.testing.assert_array_equal(s.lag_state, u0)
    for k in range(1, 60):
        s.apply(u1, np.zeros((1, 9)))
        expected = u1 + (u0 - u1) * math.exp(-k * DT / T)
        np.testing.assert_allclose(s.lag_state, expected, rtol=0, atol=1e-12 * 5e3)


@pytest.mark.parametrize("T", [0.003, 0.04, 0.5])
def test_lag_step_means_give_exact_impulse(T):
    """Step means times dt equal the integral of tau(t) of the ODE under a ZOH command (solve_ivp)."""
    rng = np.random.default_rng(1)
    K = 40
    cmds = rng.uniform(-1e4, 1e4, size=(K, 6))
    s = _state(ActuatorDynamics(slewing_lag=T, winch_lag=T))
    means = np.array([s.apply(cmds[k][None], np.zeros((1, 6)))[0] for k in range(K)])

    tau = cmds[0].copy()  # steady-state start
    for k in range(K):
        u = cmds[k]
        # state: (tau (6,), integral of tau (6,))
        sol = solve_ivp(
            lambda t, y, u=u: np.concatenate([(u - y[:6]) / T, y[:6]]),
            (0.0, DT),
            np.concatenate([tau, np.zeros(6)]),
            method="DOP853",
            rtol=1e-12,
            atol=1e-9,
        )
        tau = sol.y[:6, -1]
        impulse = sol.y[6:, -1]
        np.testing.assert_allclose(means[k] * DT, impulse, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(s_lag_after(cmds, k, T), tau, rtol=1e-8, atol=1e-6)


def s_lag_after(cmds, k, T):
    """Lag state after step k by replaying the commands in a fresh ActuatorState."""
    s = _state(ActuatorDynamics(slewing_lag=T, winch_lag=T))
    for j in range(k + 1):
        s.apply(cmds[j][None], np.zeros((1, 6)))
    return s.lag_state[0]


def test_lag_mean_small_dt_over_T_is_stable():
    """dt/T tiny (T = 1 s, dt = 1e-9 s): the mean stays (1 - x/2)-accurate, no cancellation."""
    s = ActuatorState(6, 1, 1e-9)
    s.configure(0, ActuatorDynamics(slewing_lag=1.0, winch_lag=1.0))
    s.reset(0)
    s.apply(np.zeros((1, 6)), np.zeros((1, 6)))
    out = s.apply(np.ones((1, 6)), np.zeros((1, 6)))
    # mean = u + (0 - u)(1 - x/2 + ...), x = 1e-9 -> out = x/2 = 5e-10
    np.testing.assert_allclose(out, 5e-10, rtol=1e-6)


def test_lag_T_to_zero_gives_command():
    rng = np.random.default_rng(2)
    for T in (1e-9, 1e-13, 0.0):
        s = _state(ActuatorDynamics(slewing_lag=T, winch_lag=T))
        s.apply(np.full((1, 6), 1e4), np.zeros((1, 6)))
        for _ in range(5):
            u = rng.uniform(-1e4, 1e4, size=(1, 6))
            out = s.apply(u, np.zeros((1, 6)))
            assert np.all(np.isfinite(out))
            # error (tau_k - u) T/dt <= 2e4 * 1e-7: 1e-6 relative to the command range (1e4)
            np.testing.assert_allclose(out, u, rtol=1e-6, atol=1e-6 * 1e4)
            np.testing.assert_allclose(s.lag_state, u, rtol=1e-12, atol=1e-12 * 1e4)


# ---------------------------------------------------------------- friction


def _friction(s, v, dof=6):
    """f(qdot) = command - output with no lag."""
    u = np.full(v.shape, 123.0)
    s.reset(np.arange(v.shape[0]))
    return u - s.apply(u, v)


def test_friction_dissipates_and_opposes_velocity():
    rng = np.random.default_rng(3)
    dyn = ActuatorDynamics(
        slewing_coulomb_friction=500.0,
        slewing_viscous_friction=2e3,
        winch_coulomb_friction=1e3,
        winch_viscous_friction=5e3,
        friction_velocity=1e-2,
    )
    n = 64
    s = _state(dyn, n=n)
    v = rng.normal(scale=0.05, size=(n, 6)) * rng.choice([1e-3, 1.0, 100.0], size=(n, 6))
    v[0] = 0.0
    v[1, :3] = -1e-12
    v[1, 3:] = 1e-12
    f = _friction(s, v)
    assert np.all(f * v >= 0.0)  # friction power -f.v <= 0
    np.testing.assert_array_equal(f[0], 0.0)
    nz = v != 0
    assert np.all(np.sign(f[nz]) == np.sign(v[nz]))
    # exact model
    Fc = np.array([500.0] * 3 + [1e3] * 3)
    Fv = np.array([2e3] * 3 + [5e3] * 3)
    np.testing.assert_allclose(f, Fc * np.tanh(v / 1e-2) + Fv * v, rtol=1e-12, atol=1e-9)


def test_coulomb_saturates():
    dyn = ActuatorDynamics(slewing_coulomb_friction=700.0, winch_coulomb_friction=1500.0, friction_velocity=1e-3)
    s = _state(dyn, n=2)
    v = np.array([[0.1, -0.2, 1.0, 0.05, -3.0, 0.5], [-0.1, 0.2, -1.0, -0.05, 3.0, -0.5]])  # >= 50 v_eps
    f = _friction(s, v)
    Fc = np.array([700.0] * 3 + [1500.0] * 3)
    np.testing.assert_allclose(f, Fc * np.sign(v), rtol=1e-12)
    # and is linear near 0: F_c qdot / v_eps
    vs = np.full((2, 6), 1e-7)
    np.testing.assert_allclose(_friction(s, vs), np.broadcast_to(Fc * 1e-4, (2, 6)), rtol=1e-6)


def test_cylinders_have_no_friction_in_dof9():
    rng = np.random.default_rng(4)
    dyn = ActuatorDynamics(
        slewing_coulomb_friction=500.0, winch_coulomb_friction=800.0,
        slewing_viscous_friction=100.0, winch_viscous_friction=300.0,
    )
    s = _state(dyn, dof=9, n=5)
    u = rng.uniform(-1e5, 1e5, size=(5, 9))
    v = rng.normal(size=(5, 9))
    out = s.apply(u, v)
    np.testing.assert_array_equal(out[:, 6:], u[:, 6:])
    assert np.all((u - out)[:, :6] * v[:, :6] > 0)
    # with a cylinder lag the cylinders lag but still have no friction
    s2 = _state(ActuatorDynamics(cylinder_lag=0.1, winch_coulomb_friction=800.0), dof=9)
    s2.apply(np.zeros((1, 9)), np.ones((1, 9)))
    out = s2.apply(np.full((1, 9), 1e3), np.ones((1, 9)))
    mean = (0.1 / DT) * (1 - math.exp(-DT / 0.1))
    np.testing.assert_allclose(out[0, 6:], 1e3 * (1 - mean), rtol=1e-12)
    np.testing.assert_array_equal(out[0, :3], 1e3)
    np.testing.assert_allclose(out[0, 3:6], 1e3 - 800.0 * math.tanh(1e3), rtol=1e-12)


# ---------------------------------------------------------------- reset and envs


def test_reset_starts_in_steady_state():
    dyn = ActuatorDynamics(slewing_lag=0.3, winch_lag=0.2, winch_coulomb_friction=400.0, winch_viscous_friction=50.0)
    s = _state(dyn)
    for _ in range(20):
        s.apply(np.full((1, 6), -8e3), np.zeros((1, 6)))
    before = s.lag_state
    assert np.all(np.abs(before + 8e3) < 4e3)
    s.reset(0)
    assert np.all(np.isnan(s.lag_state))
    u = np.array([[1e3, 2e3, 3e3, 4e3, 5e3, 6e3]])
    v = np.array([[0.0, 0.1, -0.1, 0.2, -0.3, 0.0]])
    out = s.apply(u, v)
    f = np.array([0, 0, 0, 400 * math.tanh(0.2 / 1e-3) + 50 * 0.2, 400 * math.tanh(-0.3 / 1e-3) - 50 * 0.3, 0])
    np.testing.assert_allclose(out[0], u[0] - f, rtol=1e-12)
    np.testing.assert_array_equal(s.lag_state, u)
    # and the lag acts again from the next step on
    out2 = s.apply(np.zeros((1, 6)), np.zeros((1, 6)))
    assert np.all(np.abs(out2[0]) > 0.9 * np.abs(u[0]))


def test_per_env_independence_and_index_subset():
    rng = np.random.default_rng(5)
    dyns = [
        ActuatorDynamics(slewing_lag=0.2, winch_lag=0.05),
        ActuatorDynamics(slewing_coulomb_friction=300.0, winch_viscous_friction=1e3),
        ActuatorDynamics(),
        ActuatorDynamics(winch_lag=0.5, winch_coulomb_friction=900.0, friction_velocity=0.1),
    ]
    n = len(dyns)
    batch = ActuatorState(6, n, DT)
    singles = []
    for i, d in enumerate(dyns):
        batch.configure(i, d)
        singles.append(_state(d))
    batch.reset(np.arange(n))
    for _ in range(10):
        u = rng.uniform(-1e4, 1e4, size=(n, 6))
        v = rng.normal(scale=0.3, size=(n, 6))
        out = batch.apply(u, v)
        for i in range(n):
            np.testing.assert_array_equal(out[i], singles[i].apply(u[i][None], v[i][None])[0])
    np.testing.assert_array_equal(out[2], u[2])  # identity env untouched by its neighbours

    # index subset: only envs 0 and 3 advance, rows in the order of the index
    before = batch.lag_state
    idx = np.array([3, 0])
    u = rng.uniform(-1e4, 1e4, size=(2, 6))
    v = rng.normal(size=(2, 6))
    out = batch.apply(u, v, index=idx)
    after = batch.lag_state
    np.testing.assert_array_equal(after[[1, 2]], before[[1, 2]])
    np.testing.assert_array_equal(out[0], singles[3].apply(u[0][None], v[0][None])[0])
    np.testing.assert_array_equal(out[1], singles[0].apply(u[1][None], v[1][None])[0])
    np.testing.assert_array_equal(after[3], singles[3].lag_state[0])
    np.testing.assert_array_equal(after[0], singles[0].lag_state[0])
    # reset of a subset: env 3 restarts in steady state, env 0 keeps its lag
    batch.reset([3])
    u = np.full((n, 6), 77.0)
    out = batch.apply(u, np.zeros((n, 6)))
    np.testing.assert_array_equal(out[3], u[3])
    assert np.all(out[0] != u[0])
    # scalar index accepts (dof,) arrays
    r = batch.apply(np.full(6, 5.0), np.zeros(6), index=2)
    assert r.shape == (6,)
    np.testing.assert_array_equal(r, 5.0)


def test_apply_shape_errors():
    s = ActuatorState(9, 3, DT)
    with pytest.raises(ValueError, match=r"command must have shape \(3, 9\)"):
        s.apply(np.zeros((3, 6)), np.zeros((3, 9)))
    with pytest.raises(ValueError, match=r"qdot must have shape \(3, 9\)"):
        s.apply(np.zeros((3, 9)), np.zeros((9,)))
    with pytest.raises(ValueError, match=r"command must have shape \(2, 9\)"):
        s.apply(np.zeros((3, 9)), np.zeros((2, 9)), index=[0, 2])
    with pytest.raises(ValueError, match="index"):
        s.apply(np.zeros((1, 9)), np.zeros((1, 9)), index=[5])
    with pytest.raises(ValueError, match="dof"):
        ActuatorState(7, 1, DT)
    with pytest.raises(ValueError, match="dt"):
        ActuatorState(6, 1, 0.0)


# ---------------------------------------------------------------- validation and serialisation

FIELDS = [
    ("slewing_coulomb_friction", 2e4),
    ("slewing_viscous_friction", 1e5),
    ("winch_coulomb_friction", 2e4),
    ("winch_viscous_friction", 1e5),
    ("slewing_lag", 1.0),
    ("winch_lag", 1.0),
    ("cylinder_lag", 1.0),
    ("friction_velocity", 1.0),
]


@pytest.mark.parametrize("name,hi", FIELDS)
def test_validation_names_field(name, hi):
    ActuatorDynamics(**{name: hi})  # the bound itself is allowed
    for bad in (True, np.bool_(False), float("nan"), float("inf"), -0.1, hi * 1.01, "1", None):
        with pytest.raises(ValueError, match=rf"ActuatorDynamics\.{name} must be a number in"):
            ActuatorDynamics(**{name: bad})


def test_validation_message_and_friction_velocity_open_at_zero():
    with pytest.raises(ValueError, match=r"^ActuatorDynamics\.winch_lag must be a number in \[0, 1\] s, got -0\.1$"):
        ActuatorDynamics(winch_lag=-0.1)
    with pytest.raises(ValueError, match=r"friction_velocity must be a number in \(0, 1\]"):
        ActuatorDynamics(friction_velocity=0.0)
    d = ActuatorDynamics(winch_lag=np.float32(0.25), slewing_coulomb_friction=3)
    assert type(d.winch_lag) is float and type(d.slewing_coulomb_friction) is float


def test_dict_round_trip_and_unknown_key():
    d = ActuatorDynamics(
        slewing_coulomb_friction=1.5, slewing_viscous_friction=2.5, winch_coulomb_friction=3.5,
        winch_viscous_friction=4.5, slewing_lag=0.1, winch_lag=0.2, cylinder_lag=0.3, friction_velocity=0.02,
    )
    assert ActuatorDynamics.from_dict(d.to_dict()) == d
    assert ActuatorDynamics.from_dict({}) == ActuatorDynamics()
    with pytest.raises(ValueError, match=r"unknown key.*winch_lagg.*allowed keys.*winch_lag"):
        ActuatorDynamics.from_dict({"winch_lagg": 0.1})


def test_vectors_order():
    d = ActuatorDynamics(
        slewing_coulomb_friction=1.0, slewing_viscous_friction=2.0, winch_coulomb_friction=3.0,
        winch_viscous_friction=4.0, slewing_lag=0.1, winch_lag=0.2, cylinder_lag=0.3,
    )
    c, v, lag = d.vectors(9)
    np.testing.assert_array_equal(c, [1, 1, 1, 3, 3, 3, 0, 0, 0])
    np.testing.assert_array_equal(v, [2, 2, 2, 4, 4, 4, 0, 0, 0])
    np.testing.assert_array_equal(lag, [0.1] * 3 + [0.2] * 3 + [0.3] * 3)
    c6, v6, lag6 = d.vectors(6)
    assert c6.shape == v6.shape == lag6.shape == (6,)
    np.testing.assert_array_equal(lag6, lag[:6])
