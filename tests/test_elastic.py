"""The elastic-cable plant (cpmmc_gym.elastic, cpmmc_gym.elastic_model; docs/model.md s. 10).

Physics against physics:

* the rope law against the numpy geometry of conftest (tension, stretch, never pushing);
* free fall is exactly -g e_z with every rope slack;
* energy (kinetic + gravitational + elastic, computed here from conftest's
  geometry) is conserved undamped and never increases damped;
* small oscillations about the static equilibrium have the frequencies of
  the linearised model (a Hessian of the potential computed here);
* as EA grows and m_w shrinks, the load path under PD converges to the
  rigid plant's, at first order in 1/EA;
* the default sub-steps are within 1 mm of a 16x finer integration over a
  trial with slack and re-tightening; snap events are detected;
* an independent multibody model in MuJoCo (spatial tendons with a
  dead-band spring, slide-joint winches with armature, hinge turrets) gives
  the same load path within 1 mm over that trial;
* the batch kernel equals single calls; status codes; bad parameters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmmc_gym import CPMMCModel, CPMMCParams, InfeasibleConfigurationError
from cpmmc_gym.elastic import (
    N_ROPE_ROWS,
    OMEGA_H_MAX,
    elastic_step_kernel,
)
from cpmmc_gym.elastic_model import ElasticCPMMCModel, ElasticState
from cpmmc_gym.status import NO_INTERSECTION, NON_FINITE, OK
from conftest import CENTRE_Y, helix, ref_theta, ref_tips

DT = 0.01
P_REST = np.array([10.0, CENTRE_Y, 6.0])


def elastic(luffing="fixed", **kw) -> ElasticCPMMCModel:
    return CPMMCModel(CPMMCParams(cable="elastic", luffing=luffing, **kw))


# -------------------------------------------------- independent references
def ref_energy(params: CPMMCParams, state) -> float:
    """Kinetic + gravitational + elastic energy from conftest's geometry (docs/model.md s. 5.1, 10.4)."""
    q, qd, P, Pd = (np.asarray(a, dtype=float) for a in state)
    m, g = params.payload_mass, params.gravity
    jbar = params.boom_mass * params.boom_length**2 / 3.0
    if params.luffing == "fixed":
        th = np.full(3, params.luffing_angle)
        kin_luff = 0.0
    else:
        th = ref_theta(params, q[6:9])
        eps = 1e-6
        dth = (ref_theta(params, q[6:9] + eps) - ref_theta(params, q[6:9] - eps)) / (2 * eps)
        kin_luff = 0.5 * jbar * np.sum((dth * qd[6:9]) ** 2)  # 1/2 Jbar theta_dot^2 (eq. 49)
    kin_slew = 0.5 * np.sum((jbar * np.cos(th) ** 2 + params.turret_inertia) * qd[0:3] ** 2)  # eq. 50 + turret
    kin = 0.5 * m * Pd @ Pd + 0.5 * params.winch_mass * qd[3:6] @ qd[3:6] + kin_slew + kin_luff
    grav = m * g * P[2] + np.sum(params.boom_mass * g * params.boom_cog_distance * np.sin(th))
    delta = np.linalg.norm(P - ref_tips(params, q), axis=1) - q[3:6]
    el = np.sum(params.rope_stiffness * np.maximum(delta, 0.0) ** 2 / (2.0 * q[3:6]))
    return kin + grav + el


def run(model, state, tau_fn, duration, n_substeps, record=None):
    """Integrate ``duration`` seconds with tau = tau_fn(t, state) held per control step; returns lists."""
    Ps, reports, states = [state.P.copy()], [], [state]
    for k in range(int(round(duration / DT))):
        tau = tau_fn(k * DT, state)
        state, rep = model.plant_step(state, tau, dt=DT, n_substeps=n_substeps)
        Ps.append(state.P.copy())
        reports.append(rep)
        states.append(state)
    return np.array(Ps), reports, states


def pd_gains(model, q0):
    """The rigid plant-scaled PD (omega = 2 rad/s, zeta = 1 per joint on diag M of the nominal model)."""
    I = np.diag(model.mass_matrix(q0))
    return 4.0 * I, 4.0 * I


def slack_manoeuvre(model, q_ref, tau_hold):
    """PD about the rest configuration plus a winch pay-out pulse and brake: slack, free fall, snap."""
    Kp, Kd = pd_gains(model, q_ref)
    T0 = -tau_hold[3:6]
    pulse = np.zeros(model.dof)

    def tau_fn(t, s):
        pulse[:] = 0.0
        if t < 0.12:
            pulse[3:6] = T0 + 25e3  # pays out faster than the load falls: the ropes go slack
        elif t < 0.24:
            pulse[3:6] = -25e3  # brake: the ropes snap taut
        pulse[0:3] = 3e3 * math.sin(6.0 * t)  # slew the booms a little as well
        return tau_hold + pulse + Kp * (q_ref - s.q) - Kd * s.qdot

    return tau_fn


# ------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(cable="elastic", rope_stiffness=0.0), "rope_stiffness"),
        (dict(cable="elastic", rope_stiffness=-1e7), "rope_stiffness"),
        (dict(cable="elastic", rope_stiffness=math.inf), "rope_stiffness"),
        (dict(cable="elastic", rope_stiffness=math.nan), "rope_stiffness"),
        (dict(cable="elastic", winch_mass=0.0), "winch_mass"),
        (dict(cable="elastic", winch_mass=math.nan), "winch_mass"),
        (dict(cable="elastic", winch_mass=-5.0), "winch_mass"),
        (dict(cable="elastic", rope_damping=-0.01), "rope_damping"),
        (dict(cable="elastic", rope_damping=math.nan), "rope_damping"),
        (dict(rope_stiffness=1e7), "rope_stiffness"),  # elastic-only with cable="rigid"
        (dict(cable="rigid", winch_mass=500.0), "winch_mass"),
        (dict(rope_damping=0.0), "rope_damping"),
    ],
)
def test_bad_rope_parameters_raise_naming_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        CPMMCParams(**kw)


def test_unknown_cable_lists_the_known_ones():
    with pytest.raises(ValueError, match="'rigid', 'elastic'"):
        CPMMCParams(cable="springy")


def test_defaults_and_replace():
    rigid = CPMMCParams()
    assert rigid.cable == "rigid" and rigid.rope_stiffness is None and not rigid.elastic
    assert type(CPMMCModel(rigid)) is CPMMCModel
    e = CPMMCParams(cable="elastic")
    assert (e.rope_stiffness, e.rope_damping, e.winch_mass) == (1.8e7, 0.02, 1000.0)
    assert isinstance(CPMMCModel(e), ElasticCPMMCModel)
    # replace keeps the rope, switching back to rigid drops it, naming it then raises
    assert e.replace(payload_mass=7000.0).rope_stiffness == 1.8e7
    assert e.replace(cable="rigid") == rigid
    with pytest.raises(ValueError, match="rope_stiffness"):
        e.replace(cable="rigid", rope_stiffness=1e8)
    assert rigid.replace(cable="elastic", winch_mass=10.0).winch_mass == 10.0
    with pytest.raises(ValueError, match="cable='elastic'"):
        rigid.rope_vector()
    # the elastic plant's nominal model is the rigid one, unchanged
    q = CPMMCModel(rigid).inverse_kinematics(P_REST)
    np.testing.assert_array_equal(CPMMCModel(e).mass_matrix(q), CPMMCModel(rigid).mass_matrix(q))
    np.testing.assert_array_equal(CPMMCModel(e).gravity_vector(q), CPMMCModel(rigid).gravity_vector(q))


# ------------------------------------------------------------- rope law
@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_rope_law_and_tensions_never_negative(luffing, rng):
    model = elastic(luffing)
    par = model.params
    s0, _ = model.equilibrium_state(P_REST)
    n = 200
    q = np.repeat(s0.q[None], n, 0)
    q[:, 0:3] += rng.uniform(-0.05, 0.05, (n, 3))
    q[:, 3:6] += rng.uniform(-0.05, 0.05, (n, 3))  # slack and taut
    qd = rng.standard_normal((n, model.dof)) * 0.5
    P = P_REST + rng.uniform(-0.05, 0.05, (n, 3))
    Pd = rng.standard_normal((n, 3)) * 2.0  # fast enough to clip the damping force
    state = ElasticState(q, qd, P, Pd)
    T = model.rope_tensions(state)
    delta = model.rope_stretch(state)
    assert (T >= 0.0).all()
    m_star = par.payload_mass * par.winch_mass / (par.payload_mass + par.winch_mass)
    n_clipped = 0
    for i in range(n):
        A = ref_tips(par, q[i])
        # tip velocity by central differences of the reference geometry
        eps = 1e-6
        Ad = (ref_tips(par, q[i] + eps * qd[i]) - ref_tips(par, q[i] - eps * qd[i])) / (2 * eps)
        r = P[i] - A
        d = np.linalg.norm(r, axis=1)
        e = r / d[:, None]
        dl = d - q[i, 3:6]
        ddl = np.einsum("ij,ij->i", e, Pd[i] - Ad) - qd[i, 3:6]
        k = par.rope_stiffness / q[i, 3:6]
        c = 2.0 * par.rope_damping * np.sqrt(k * m_star)
        ref = np.where(dl > 0.0, np.maximum(0.0, k * dl + c * ddl), 0.0)
        n_clipped += int(np.sum((dl > 0) & (k * dl + c * ddl < 0)))
        np.testing.assert_allclose(delta[i], dl, rtol=0, atol=1e-12)
        np.testing.assert_allclose(T[i], ref, rtol=1e-7, atol=1e-6)
    assert n_clipped > 0 and (delta <= 0).any() and (delta > 0).any()  # every branch exercised


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_free_fall_with_every_rope_slack(luffing, rng):
    model = elastic(luffing)
    s0, tau = model.equilibrium_state(P_REST)
    q = s0.q.copy()
    q[3:6] += 0.5  # 0.5 m of slack on every rope
    Pd = np.array([0.3, -0.2, 0.5])
    state = ElasticState(q, np.zeros(model.dof), s0.P, Pd)
    qdd, Pdd = model.plant_accelerations(state, tau)
    assert Pdd.tolist() == [0.0, 0.0, -model.params.gravity]
    # and the integrated path is the parabola, every rope reported slack with zero tension
    new, rep = model.plant_step(state, np.zeros(model.dof), dt=0.1, n_substeps=3)
    t = 0.1
    np.testing.assert_allclose(new.P, s0.P + Pd * t - 0.5 * model.params.gravity * t * t * np.r_[0, 0, 1], atol=1e-13)
    assert rep.slack.all() and (rep.tension == 0).all() and (rep.peak_tension == 0).all()


# ------------------------------------------------------------- energy
def test_energy_conserved_undamped_zero_control():
    """Zero control and disturbance, rope_damping = 0 (6 inputs): the winches run free, the load drops.

    (With zero control the 9-input model's booms fall over or luff up and leave the cylinders' range
    within the 4 s; its energy is tested under a constant holding force, the next test.)
    """
    luffing = "fixed"
    model = elastic(luffing, rope_damping=0.0)
    state, _ = model.equilibrium_state(P_REST + np.r_[0, 0, 4.0])
    n_sub = model.plant_substeps(DT, state.q, state.P)
    assert n_sub == 4  # the documented default for the paper's geometry (docs/model.md s. 10.7)
    tau = np.zeros(model.dof)
    E0 = ref_energy(model.params, state) - tau @ state.q
    drift = 0.0
    for _ in range(400):  # 4 s
        state, _ = model.plant_step(state, tau, dt=DT, n_substeps=n_sub)
        drift = max(drift, abs(ref_energy(model.params, state) - tau @ state.q - E0) / abs(E0))
    print(f"{luffing}: n_sub {n_sub}, relative energy drift over 4 s {drift:.2e}, load Z {state.P[2]:.2f} m")
    assert state.P[2] < P_REST[2] + 4.0 - 1.0  # it did move: the load fell more than a metre
    assert drift <= 1e-6
    # the model's own energy is the same function
    assert sum(model.plant_energy(state)) == pytest.approx(ref_energy(model.params, state), rel=1e-12)


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_energy_conserved_undamped_through_slack_and_snap(luffing):
    """Thrown up from the static equilibrium under a constant holding force: E - tau . q is conserved."""
    model = elastic(luffing, rope_damping=0.0)
    s0, tau = model.equilibrium_state(P_REST)
    throw = {"fixed": 0.5, "actuated": 0.8}[luffing]  # [m/s] upwards: slack, free flight, snaps
    state = ElasticState(s0.q, s0.qdot, s0.P, throw * np.array([0.2, -0.1, 1.0]))
    n_sub = model.plant_substeps(DT, state.q, state.P)
    E0 = ref_energy(model.params, state) - tau @ state.q
    drift, slack, snaps = 0.0, 0, 0
    for _ in range(400):
        state, rep = model.plant_step(state, tau, dt=DT, n_substeps=n_sub)
        drift = max(drift, abs(ref_energy(model.params, state) - tau @ state.q - E0) / abs(E0))
        slack += int(rep.slack.any())
        snaps += int(rep.snaps.sum())
    print(f"{luffing}: slack steps {slack}, snaps {snaps}, relative drift of E - tau.q {drift:.2e}")
    assert slack > 10 and snaps >= 3
    assert drift <= 1e-6


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_damped_energy_never_increases(luffing):
    model = elastic(luffing)  # default damping 0.02
    s0, tau = model.equilibrium_state(P_REST)
    state = ElasticState(s0.q, s0.qdot, s0.P, np.array([0.2, -0.1, 1.0]))
    n_sub = model.plant_substeps(DT, state.q, state.P)
    E = [ref_energy(model.params, state) - tau @ state.q]
    for _ in range(300):
        state, _ = model.plant_step(state, tau, dt=DT, n_substeps=n_sub)
        E.append(ref_energy(model.params, state) - tau @ state.q)
    dE = np.diff(E)
    scale = abs(E[0])
    assert dE.max() <= 1e-9 * scale  # never increases (up to RK4's local error)
    assert E[0] - E[-1] > 100.0  # and it does dissipate [J]


# ------------------------------------------------------------- oscillation
def _potential(params, x, m):
    """m g Z + sum EA/(2 l) delta^2, x = (phi_1..3, l_1..3, P) of the 6-input model."""
    q = x[0:6]
    P = x[6:9]
    delta = np.linalg.norm(P - ref_tips(params, q), axis=1) - q[3:6]
    return m * params.gravity * P[2] + np.sum(params.rope_stiffness * np.maximum(delta, 0) ** 2 / (2 * q[3:6]))


def test_small_oscillation_has_the_linearised_frequency():
    model = elastic(rope_damping=0.0)
    par = model.params
    s0, tau = model.equilibrium_state(P_REST)
    x0 = np.r_[s0.q, s0.P]
    # linearised model: the Hessian of the potential by central differences (the holding force is linear in q)
    h = 1e-5
    H = np.empty((9, 9))
    for i in range(9):
        for j in range(9):
            ei = np.eye(9)[i] * h
            ej = np.eye(9)[j] * h
            H[i, j] = (_potential(par, x0 + ei + ej, par.payload_mass) - _potential(par, x0 + ei - ej, par.payload_mass)
                       - _potential(par, x0 - ei + ej, par.payload_mass)
                       + _potential(par, x0 - ei - ej, par.payload_mass)) / (4 * h * h)
    M = np.r_[[par.slewing_inertia(par.luffing_angle)] * 3, [par.winch_mass] * 3, [par.payload_mass] * 3]
    Mi = 1 / np.sqrt(M)
    w2, V = np.linalg.eigh(Mi[:, None] * H * Mi[None, :])
    modes = Mi[:, None] * V
    j = 6 + int(np.argmax(np.abs(modes[8, 6:])))  # the rope mode with the most vertical load motion
    omega = math.sqrt(w2[j])
    # the model's rope-mode formula (no geometric stiffness) gives the same three fast modes within 0.1 %
    np.testing.assert_allclose(model.rope_mode_frequencies(s0.q, s0.P), np.sqrt(w2[-3:]), rtol=1e-3)
    # excite that mode with 1 mm of vertical load motion and measure the period
    v = modes[:, j] * (1e-3 / modes[8, j])
    state = ElasticState(s0.q + v[0:6], s0.qdot, s0.P + v[6:9], s0.Pdot)
    n_sub = 4 * model.plant_substeps(DT, s0.q, s0.P)
    z = [state.P[2] - s0.P[2]]
    for _ in range(100):  # 1 s, about 6 periods
        state, rep = model.plant_step(state, tau, dt=DT, n_substeps=n_sub)
        assert not rep.slack.any()
        z.append(state.P[2] - s0.P[2])
    z = np.array(z)
    t = np.arange(len(z)) * DT
    i = np.flatnonzero(np.sign(z[:-1]) != np.sign(z[1:]))
    crossings = t[i] - z[i] * DT / (z[i + 1] - z[i])
    measured = math.pi / np.mean(np.diff(crossings))
    assert measured == pytest.approx(omega, rel=2e-3)
    print(f"vertical mode: linearised {omega:.3f} rad/s, measured {measured:.3f} rad/s")


# ------------------------------------------------- convergence to the rigid plant
def test_converges_to_the_rigid_plant_at_first_order():
    """Paper helix under the rigid PD law on q; EA x s, m_w / s, s = 1, 2, 4: error ~ 1/s.

    (The scaling stops at s = 4: below m_w ~ K_d dt / 2 = 160 kg the sampled D term of the winch loop,
    held over 10 ms, is unstable on the bare winch inertia; the rigid plant's massless winch has no
    such mode.  Separately, EA x 1e4 at m_w = 1000 kg leaves 5.3 cm: the winch inertia dominates.)
    """
    rigid = CPMMCModel(CPMMCParams())
    T = 4.0
    n = int(T / DT)
    t = np.arange(n + 1) * DT
    Pd_, Pdd_, Pddd_ = helix(t)
    qd, qdd, _ = rigid.joint_trajectory(Pd_, Pdd_, Pddd_)
    Kp, Kd = pd_gains(rigid, qd[0])
    G = rigid.gravity_vector(qd)
    q, v = qd[0].copy(), qdd[0].copy()
    P_rigid = [rigid.forward_kinematics(q)]
    for k in range(n):
        tau = G[k] + Kp * (qd[k] - q) + Kd * (qdd[k] - v)
        q, v = rigid.step(q, v, tau, dt=DT, n_substeps=1)
        P_rigid.append(rigid.forward_kinematics(q))
    P_rigid = np.array(P_rigid)
    errors = []
    scales = (1.0, 2.0, 4.0)
    for s in scales:
        model = elastic(rope_stiffness=1.8e7 * s, winch_mass=1000.0 / s)
        state, _ = model.equilibrium_state(Pd_[0], Pdd_[0], Pddd_[0])
        n_sub = model.plant_substeps(DT, qd, Pd_)
        Ps = [state.P]
        for k in range(n):
            tau = G[k] + Kp * (qd[k] - state.q) + Kd * (qdd[k] - state.qdot)
            state, _ = model.plant_step(state, tau, dt=DT, n_substeps=n_sub)
            Ps.append(state.P)
        errors.append(np.abs(np.array(Ps) - P_rigid).max())
    rate = np.polyfit(np.log(scales), np.log(errors), 1)[0]
    print("load-path error vs rigid [m]:", dict(zip(scales, errors)), f"rate {rate:.2f}")
    assert errors[0] < 0.1  # the default rope and winch change the PD path by centimetres
    assert -1.2 < rate < -0.8  # first order
    assert errors[-1] < errors[0] / 3


# ------------------------------------------------- integration accuracy and snap
def test_default_substeps_within_1mm_of_16x_finer_with_slack_and_snap():
    model = elastic()
    s0, tau_hold = model.equilibrium_state(P_REST)
    n_sub = model.plant_substeps(DT, s0.q, s0.P)
    tau_fn = slack_manoeuvre(model, s0.q, tau_hold)
    P1, rep1, _ = run(model, s0, tau_fn, 2.0, n_sub)
    P16, _, _ = run(model, s0, tau_fn, 2.0, 16 * n_sub)
    slack_steps = sum(int(r.slack.all()) for r in rep1)
    snaps = sum(int(r.snaps.sum()) for r in rep1)
    peak = max(r.peak_tension.max() for r in rep1)
    err = np.abs(P1 - P16).max()
    print(f"n_sub {n_sub}, all-slack steps {slack_steps}, snaps {snaps}, peak {peak:.0f} N, "
          f"static {-tau_hold[3]:.0f} N, default vs 16x finer {err * 1e3:.3f} mm")
    assert slack_steps >= 5 and snaps >= 3  # the trial does go slack and snap taut
    assert peak > 2.0 * (-tau_hold[3])  # a snap load well above the static tension
    assert err < 1e-3


def test_snap_event_is_detected_when_a_slack_rope_tightens():
    model = elastic()
    s0, tau = model.equilibrium_state(P_REST)
    q = s0.q.copy()
    q[3] += 0.02  # rope 1 slack by 2 cm minus its stretch
    state = ElasticState(q, s0.qdot, s0.P, s0.Pdot)
    reports = []
    for _ in range(30):
        state, rep = model.plant_step(state, tau, dt=DT, n_substeps=4)
        reports.append(rep)
    slack = np.array([r.slack[0] for r in reports])
    snaps = np.array([r.snaps[0] for r in reports])
    first_taut = int(np.argmin(slack))
    assert slack[0] and not slack[first_taut]
    assert snaps[first_taut] == 1 and snaps[:first_taut].sum() == 0  # counted in the step where it happens
    assert all(r.snaps[1:].sum() == 0 for r in reports[: first_taut])  # ropes 2, 3 stayed taut


# ------------------------------------------------- independent multibody model
def _mujoco_model(model, s0):
    """The 6-input elastic plant in MuJoCo: hinge turrets (armature J_s), slide winches (armature m_w),
    a point-mass load on three slide joints, spatial tendons drum -> tip -> load with a dead-band spring."""
    par = model.params
    O = par.slewing_centres
    psi = par.home_headings
    rho = par.boom_length * math.cos(par.luffing_angle) - par.boom_foot_offset
    zt = par.boom_length * math.sin(par.luffing_angle)
    C = 100.0  # drum site height above the tip: the tendon is (C - l) + |P - A|, dead band below C
    tiny = 'mass="1e-6" diaginertia="1e-9 1e-9 1e-9"'
    js = par.slewing_inertia(par.luffing_angle)
    cranes = ""
    tendons = ""
    for i in range(3):
        tip = f"{rho * math.cos(psi[i])} {rho * math.sin(psi[i])} {zt}"
        cranes += f"""
    <body name="turret{i}" pos="{O[i, 0]} {O[i, 1]} 0">
      <joint name="slew{i}" type="hinge" axis="0 0 1" armature="{js}"/>
      <inertial pos="0 0 0" {tiny}/>
      <site name="tip{i}" pos="{tip}"/>
      <body name="winch{i}" pos="{tip}">
        <joint name="winch{i}" type="slide" axis="0 0 -1" armature="{par.winch_mass}"/>
        <inertial pos="0 0 0" {tiny}/>
        <site name="drum{i}" pos="0 0 {C}"/>
      </body>
    </body>"""
        tendons += f"""
    <spatial name="rope{i}" stiffness="{par.rope_stiffness / s0.q[3 + i]}" springlength="0 {C}">
      <site site="drum{i}"/><site site="tip{i}"/><site site="load"/>
    </spatial>"""
    P = s0.P
    xml = f"""<mujoco>
  <option timestep="1e-4" integrator="RK4" gravity="0 0 {-par.gravity}"/>
  <worldbody>
    <body name="load" pos="{P[0]} {P[1]} {P[2]}">
      <joint name="lx" type="slide" axis="1 0 0"/>
      <joint name="ly" type="slide" axis="0 1 0"/>
      <joint name="lz" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{par.payload_mass}" diaginertia="1 1 1"/>
      <site name="load"/>
    </body>{cranes}
  </worldbody>
  <tendon>{tendons}
  </tendon>
</mujoco>"""
    return xml


def test_mujoco_gives_the_same_load_path_through_slack_and_snap():
    mujoco = pytest.importorskip("mujoco")
    model = elastic(rope_damping=0.0)  # MuJoCo's tendon damping is ungated (it could push): undamped on both
    par = model.params
    s0, tau_hold = model.equilibrium_state(P_REST)
    tau_fn = slack_manoeuvre(model, s0.q, tau_hold)
    n_sub = model.plant_substeps(DT, s0.q, s0.P)
    P_ours, reps, _ = run(model, s0, tau_fn, 2.0, n_sub)
    assert sum(int(r.slack.all()) for r in reps) >= 5 and sum(int(r.snaps.sum()) for r in reps) >= 3

    mj = mujoco.MjModel.from_xml_string(_mujoco_model(model, s0))
    d = mujoco.MjData(mj)
    jid = {name: mj.joint(name).id for name in [f"slew{i}" for i in range(3)] + [f"winch{i}" for i in range(3)]}
    slew = [mj.jnt_dofadr[jid[f"slew{i}"]] for i in range(3)]
    winch = [mj.jnt_dofadr[jid[f"winch{i}"]] for i in range(3)]
    load = [mj.jnt_dofadr[mj.joint(n).id] for n in ("lx", "ly", "lz")]
    for i in range(3):
        d.qpos[mj.jnt_qposadr[jid[f"slew{i}"]]] = s0.q[i]
        d.qpos[mj.jnt_qposadr[jid[f"winch{i}"]]] = s0.q[3 + i]
    steps_per_control = int(round(DT / mj.opt.timestep))
    P_mj = [s0.P.copy()]
    for k in range(int(round(2.0 / DT))):
        q = np.r_[d.qpos[[mj.jnt_qposadr[jid[f"slew{i}"]] for i in range(3)]],
                  d.qpos[[mj.jnt_qposadr[jid[f"winch{i}"]] for i in range(3)]]]
        qd = np.r_[d.qvel[slew], d.qvel[winch]]
        P = s0.P + d.qpos[load]
        tau = tau_fn(k * DT, ElasticState(q, qd, P, d.qvel[load].copy()))
        for _ in range(steps_per_control):
            # the rope's stiffness EA / l follows the paid-out length; sigma = (T^e)^2 / (2 EA) on the drum
            mujoco.mj_kinematics(mj, d)
            mujoco.mj_comPos(mj, d)
            mujoco.mj_tendon(mj, d)
            for i in range(3):
                l_i = d.qpos[mj.jnt_qposadr[jid[f"winch{i}"]]]
                k_i = par.rope_stiffness / l_i
                mj.tendon_stiffness[i] = k_i
                te = k_i * max(0.0, d.ten_length[i] - 100.0)
                d.qfrc_applied[winch[i]] = tau[3 + i] + te * te / (2 * par.rope_stiffness)
                d.qfrc_applied[slew[i]] = tau[i]
            mujoco.mj_step(mj, d)
        P_mj.append(s0.P + d.qpos[load])
    err = np.abs(np.array(P_mj) - P_ours).max()
    print(f"MuJoCo vs elastic kernel, load path over 2 s with slack and snaps: {err * 1e3:.3f} mm")
    assert err < 1e-3


# ------------------------------------------------- batch, status codes
@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_batch_step_equals_single_steps(luffing, rng):
    model = elastic(luffing)
    s0, tau = model.equilibrium_state(P_REST)
    n = 70  # more than one chunk of the batch kernel
    q = s0.q + rng.uniform(-0.02, 0.02, (n, model.dof))
    qd = rng.standard_normal((n, model.dof)) * 0.2
    P = s0.P + rng.uniform(-0.02, 0.02, (n, 3))
    Pd = rng.standard_normal((n, 3)) * 0.3
    taus = tau + rng.standard_normal((n, model.dof)) * 1000.0
    dist = rng.standard_normal((n, 9, model.dof)) * 100.0
    mass = rng.uniform(2000.0, 10000.0, n)
    batch, rep = model.plant_step(ElasticState(q, qd, P, Pd), taus, dt=DT, n_substeps=4, disturbance=dist,
                                  payload_mass=mass)
    for i in range(0, n, 7):
        one, r1 = model.plant_step(ElasticState(q[i], qd[i], P[i], Pd[i]), taus[i], dt=DT, n_substeps=4,
                                   disturbance=dist[i], payload_mass=mass[i])
        for a, b in zip(batch, one):
            np.testing.assert_allclose(a[i], b, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rep.tension[i], r1.tension, rtol=1e-11, atol=1e-7)
        np.testing.assert_array_equal(rep.snaps[i], r1.snaps)


def test_status_codes_and_the_last_valid_state():
    model = elastic()
    s0, tau = model.equilibrium_state(P_REST)
    dist = np.zeros((9, 6, 1))
    out = [np.empty(6), np.empty(6), np.empty(3), np.empty(3)]
    ropes = np.empty((N_ROPE_ROWS, 3))
    args = (model.params.vector(), model.params.rope_vector(), False, DT, 4)

    def step(q, qd, P, Pd):
        return elastic_step_kernel(q, qd, P, Pd, tau, dist, 3000.0, *args, *out, ropes)

    assert step(s0.q, s0.qdot, s0.P, s0.Pdot) == OK
    bad = s0.P.copy()
    bad[1] = math.nan
    assert step(s0.q, s0.qdot, s0.P, bad) == NON_FINITE
    q = s0.q.copy()
    q[4] = -1.0
    assert step(q, s0.qdot, s0.P, s0.Pdot) == NO_INTERSECTION
    np.testing.assert_array_equal(out[0], q)  # nothing moved: the last valid state is the start
    with pytest.raises(InfeasibleConfigurationError, match="cable length"):
        model.plant_step(ElasticState(q, s0.qdot, s0.P, s0.Pdot), tau, dt=DT, n_substeps=4)
    with pytest.raises(ValueError, match="state.P"):
        model.plant_step(ElasticState(s0.q, s0.qdot, bad, s0.Pdot), tau, dt=DT, n_substeps=4)


def test_substep_rule():
    model = elastic()
    s0, _ = model.equilibrium_state(P_REST)
    w = model.rope_mode_frequencies(s0.q, s0.P).max()
    n = model.plant_substeps(DT, s0.q, s0.P)
    assert w * DT / n <= OMEGA_H_MAX < w * DT / (n - 1)
