"""The elastic-cable plant as a model object: :class:`ElasticCPMMCModel` (docs/model.md s. 10).

``CPMMCModel(CPMMCParams(cable="elastic"))`` returns an :class:`ElasticCPMMCModel`.
It *is* a :class:`CPMMCModel`: the rigid kinematics and M, C, G, inverse
dynamics and rigid ``step`` stay what they are, the **nominal model** that
model-based controllers use (l_i read as the cable length).  The methods
prefixed ``plant_`` / ``rope_`` act on the elastic plant's state
:class:`ElasticState` ``(q, qdot, P, Pdot)``, each field (dof,)/(3,) for one
state or (N, dof)/(N, 3) for a batch, and call the kernels of
:mod:`cpmmc_gym.elastic` (one implementation; batches run the threaded
structure-of-arrays kernel).
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np
from numba import get_num_threads

from .elastic import (
    N_ROPE_ROWS,
    ROPE_PEAK_TENSION,
    ROPE_SNAPS,
    ROPE_STRETCH,
    ROPE_TENSION,
    accelerations_kernel,
    elastic_step_kernel,
    rope_state_kernel,
    substeps_for,
)
from .elastic_batch import elastic_step_soa, prepare_block_kernels
from .kinematics import luffing_angle_from_cylinder
from .model import CPMMCModel, _as_batch, _check_status, _kernel_input, _soa
from .status import OK

__all__ = ["ElasticCPMMCModel", "ElasticState", "RopeReport"]


class ElasticState(NamedTuple):
    """State of the elastic plant (docs/model.md s. 10.1).

    q : (dof,) or (N, dof)
        phi_1..3 [rad], l_1..3 the **unstretched paid-out** rope lengths [m]
        [, l_c1..3 [m]].
    qdot : like q
        Their rates.
    P, Pdot : (3,) or (N, 3)
        Load position [m] and velocity [m/s].
    """

    q: np.ndarray
    qdot: np.ndarray
    P: np.ndarray
    Pdot: np.ndarray


class RopeReport(NamedTuple):
    """Per rope, over one control step (docs/model.md s. 10.5); each (3,) or (N, 3).

    tension, stretch : at the end of the step [N], [m]; slack : stretch <= 0;
    peak_tension : max over the step's sub-step grid [N];
    snaps : slack -> taut transitions during the step (int).
    """

    tension: np.ndarray
    stretch: np.ndarray
    slack: np.ndarray
    peak_tension: np.ndarray
    snaps: np.ndarray


class ElasticCPMMCModel(CPMMCModel):
    """The CPMMC with elastic ropes and massive winches (docs/model.md s. 10).

    Parameters
    ----------
    params : CPMMCParams
        With ``cable="elastic"``; ``rope_stiffness``, ``rope_damping`` and
        ``winch_mass`` set the ropes and winches.

    Notes
    -----
    Inherited methods (``mass_matrix``, ``gravity_vector``,
    ``inverse_dynamics``, ``forward_dynamics``, ``step``, kinematics) are the
    rigid nominal model's.  The plant itself: :meth:`plant_step`,
    :meth:`plant_accelerations`, :meth:`rope_tensions`, :meth:`rope_stretch`,
    :meth:`rope_slack`, :meth:`plant_energy`, :meth:`equilibrium_state`,
    :meth:`rope_mode_frequencies`, :meth:`plant_substeps`.

    Examples
    --------
    >>> model = CPMMCModel(CPMMCParams(cable="elastic"))
    >>> state, tau = model.equilibrium_state([10.0, 5.77, 6.0])
    >>> state, ropes = model.plant_step(state, tau, dt=0.01, n_substeps=4)
    """

    def __init__(self, params=None):
        super().__init__(params)
        if not self.params.elastic:
            raise ValueError("ElasticCPMMCModel needs CPMMCParams(cable='elastic')")
        self._e = self.params.rope_vector()
        self._zero_dist3: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------ validation
    def _state(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        if not (isinstance(state, tuple) and len(state) == 4):
            raise ValueError("state must be an ElasticState (q, qdot, P, Pdot)")
        q, b = _as_batch(state[0], "state.q", self.dof)
        v, _ = _as_batch(state[1], "state.qdot", self.dof)
        P, _ = _as_batch(state[2], "state.P", 3)
        Pd, _ = _as_batch(state[3], "state.Pdot", 3)
        n = q.shape[0]
        if not (v.shape == q.shape and P.shape == (n, 3) and Pd.shape == (n, 3)):
            raise ValueError(
                f"state fields must hold the same number of states, got {q.shape}, {v.shape}, {P.shape}, {Pd.shape}"
            )
        return q, v, P, Pd, b

    def _wrap(self, q, v, P, Pd, batched) -> ElasticState:
        if batched:
            return ElasticState(q, v, P, Pd)
        return ElasticState(q[0], v[0], P[0], Pd[0])

    # ------------------------------------------------------------- dynamics
    def plant_accelerations(self, state, tau, payload_mass=None) -> tuple[np.ndarray, np.ndarray]:
        """(q_ddot, P_ddot) of the elastic plant under the total generalized force tau (s. 10.3)."""
        q, v, P, Pd, b = self._state(state)
        t2, _ = _as_batch(tau, "tau", self.dof)
        if t2.shape != q.shape:
            raise ValueError(f"tau must have the shape of state.q, {q.shape}, got {t2.shape}")
        n = q.shape[0]
        m = self._mass(payload_mass, n)
        qdd = np.empty((n, self.dof))
        Pdd = np.empty((n, 3))
        T = np.empty(3)
        dl = np.empty(3)
        st = np.empty(n, dtype=np.int64)
        for i in range(n):
            st[i] = accelerations_kernel(q[i], v[i], P[i], Pd[i], t2[i], m[i], self._p, self._e, self._actuated,
                                         qdd[i], Pdd[i], T, dl)
        _check_status(st, "plant_accelerations", b)
        return self._out(qdd, b), self._out(Pdd, b)

    def _ropes(self, state, payload_mass):
        q, v, P, Pd, b = self._state(state)
        n = q.shape[0]
        T = np.empty((n, 3))
        dl = np.empty((n, 3))
        rope_state_kernel(q, v, P, Pd, self._mass(payload_mass, n), self._p, self._e, self._actuated, T, dl)
        return T, dl, b

    def rope_tensions(self, state, payload_mass=None) -> np.ndarray:
        """T_i = max(0, EA/l_i delta_i + c_i delta_dot_i) when taut, else 0 (s. 10.2) [N]. (3,) or (N, 3)."""
        T, _, b = self._ropes(state, payload_mass)
        return self._out(T, b)

    def rope_stretch(self, state) -> np.ndarray:
        """delta_i = |P - A_i| - l_i [m] (positive: taut). (3,) or (N, 3)."""
        _, dl, b = self._ropes(state, None)
        return self._out(dl, b)

    def rope_slack(self, state) -> np.ndarray:
        """Whether each rope is slack (delta_i <= 0). (3,) or (N, 3) bool."""
        return self.rope_stretch(state) <= 0.0

    def plant_energy(self, state, payload_mass=None) -> tuple:
        """(kinetic, gravitational, elastic) energy of the elastic plant [J] (s. 10.4).

        kinetic = 1/2 m |P_dot|^2 + 1/2 m_w sum l_dot^2 + sum (1/2 a_i phi_dot_i^2 + 1/2 c_i l_c_dot_i^2);
        gravitational = m g Z + sum m_L g l_g sin(theta_i);
        elastic = sum over taut ropes EA delta_i^2 / (2 l_i).
        Floats for one state, (N,) arrays for a batch.
        """
        q, v, P, Pd, b = self._state(state)
        n = q.shape[0]
        m = self._mass(payload_mass, n)
        par = self.params
        th, _, a, cc = self._boom_inertias(q)
        kin_booms = 0.5 * (a * v[:, 0:3] ** 2).sum(1)
        if self._actuated:
            kin_booms = kin_booms + 0.5 * (cc * v[:, 6:9] ** 2).sum(1)
        kinetic = 0.5 * m * (Pd**2).sum(1) + 0.5 * par.winch_mass * (v[:, 3:6] ** 2).sum(1) + kin_booms
        grav = m * par.gravity * P[:, 2] + (par.boom_mass * par.gravity * par.boom_cog_distance * np.sin(th)).sum(1)
        tips = self.boom_tips(q).reshape(n, 3, 3)
        delta = np.linalg.norm(P[:, None, :] - tips, axis=2) - q[:, 3:6]
        elastic = (par.rope_stiffness * np.where(delta > 0.0, delta, 0.0) ** 2 / (2.0 * q[:, 3:6])).sum(1)
        if b:
            return kinetic, grav, elastic
        return float(kinetic[0]), float(grav[0]), float(elastic[0])

    def _boom_inertias(self, q):
        """Per crane (N, 3): luffing angle theta, d theta / d l_c, slewing inertia a and luffing inertia c.

        Fixed luffing: theta is the constant angle, d theta / d l_c = 0, c = 0.
        """
        par = self.params
        n = q.shape[0]
        if not self._actuated:
            th = np.full((n, 3), par.luffing_angle)
            return th, np.zeros((n, 3)), np.full((n, 3), par.slewing_inertia(par.luffing_angle)), np.zeros((n, 3))
        th = np.empty((n, 3))
        d1 = np.empty((n, 3))
        for i in range(n):
            for c in range(3):
                th[i, c], d1[i, c], _ = luffing_angle_from_cylinder(q[i, 6 + c], self._p)
        jbar = par.boom_inertia_luffing
        return th, d1, jbar * np.cos(th) ** 2 + par.turret_inertia, jbar * d1**2

    # ------------------------------------------------------------ integration
    def plant_step(
        self,
        state,
        tau,
        dt: float,
        n_substeps: int | None = None,
        disturbance: np.ndarray | Callable[[float], np.ndarray] | None = None,
        t0: float = 0.0,
        payload_mass=None,
    ) -> tuple[ElasticState, RopeReport]:
        """Integrate the elastic plant over one control step (RK4, zero-order hold on tau).

        Parameters
        ----------
        state : ElasticState
            State at t0, one or a batch.
        tau : (dof,) or (N, dof)
            Generalized force held over the step.
        dt : float
            Control step [s].
        n_substeps : int, optional
            RK4 steps per control step; default :meth:`plant_substeps` at
            ``state`` (the rule omega_max h <= 0.15).
        disturbance : array or callable, optional
            As :meth:`CPMMCModel.step`: (2 n + 1, dof), (N, 2 n + 1, dof), or
            ``f(t) -> (dof,)``.

        Returns
        -------
        (ElasticState, RopeReport)

        Raises
        ------
        InfeasibleConfigurationError
            A non-finite state, a paid-out length <= 0, a cylinder outside
            its range (status codes of :mod:`cpmmc_gym.elastic`).
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        q, v, P, Pd, b = self._state(state)
        if n_substeps is None:
            n_substeps = self.plant_substeps(dt, q, P)
        if not (isinstance(n_substeps, (int, np.integer)) and n_substeps >= 1):
            raise ValueError(f"n_substeps must be an integer >= 1, got {n_substeps!r}")
        t2, _ = _as_batch(tau, "tau", self.dof)
        if t2.shape != q.shape:
            raise ValueError(f"tau must have the shape of state.q, {q.shape}, got {t2.shape}")
        n = q.shape[0]
        rows = 2 * n_substeps + 1
        if disturbance is None:
            dist = self._zero_dist3.get(rows)
            if dist is None:
                dist = self._zero_dist3.setdefault(rows, np.zeros((rows, self.dof, 1)))
        else:
            if callable(disturbance):
                times = t0 + np.arange(rows) * (dt / (2 * n_substeps))
                d = np.asarray([disturbance(t) for t in times], dtype=np.float64)
            else:
                d = np.asarray(disturbance, dtype=np.float64)
            if d.ndim == 2:
                d = d[None]
            if d.shape[1:] != (rows, self.dof) or d.shape[0] not in (1, n) or not np.isfinite(d).all():
                raise ValueError(
                    f"disturbance must be finite with shape ({rows}, {self.dof}) or ({n}, {rows}, {self.dof}), "
                    f"got {d.shape}"
                )
            dist = _kernel_input(d.transpose(1, 2, 0))
        m = self._mass(payload_mass, n)
        if not b:
            qo, vo, Po, Pdo = np.empty(self.dof), np.empty(self.dof), np.empty(3), np.empty(3)
            ropes = np.empty((N_ROPE_ROWS, 3))
            code = elastic_step_kernel(q[0], v[0], P[0], Pd[0], t2[0], dist, float(m[0]), self._p, self._e,
                                       self._actuated, float(dt), int(n_substeps), qo, vo, Po, Pdo, ropes)
            if code != OK:
                _check_status(np.array([code]), "plant_step", b)
            new = ElasticState(qo, vo, Po, Pdo)
        else:
            qo, vo = np.empty((self.dof, n)), np.empty((self.dof, n))
            Po, Pdo = np.empty((3, n)), np.empty((3, n))
            ropes3 = np.empty((N_ROPE_ROWS, 3, n))
            st = np.empty(n, dtype=np.int64)
            prepare_block_kernels()
            elastic_step_soa(_soa(q), _soa(v), _soa(P), _soa(Pd), _soa(t2), dist, m,
                             self._p, self._e, self._actuated, float(dt), int(n_substeps),
                             qo, vo, Po, Pdo, ropes3, st, get_num_threads())
            _check_status(st, "plant_step", b)
            new = ElasticState(qo.T.copy(), vo.T.copy(), Po.T.copy(), Pdo.T.copy())
            ropes = ropes3.transpose(0, 2, 1)
        stretch = ropes[ROPE_STRETCH].copy()
        report = RopeReport(
            ropes[ROPE_TENSION].copy(), stretch, stretch <= 0.0, ropes[ROPE_PEAK_TENSION].copy(),
            ropes[ROPE_SNAPS].astype(np.int64),
        )
        return new, report

    # ------------------------------------------------------ initial states
    def equilibrium_state(self, P, P_dot=None, P_ddot=None, payload_mass=None) -> tuple[ElasticState, np.ndarray]:
        """The elastic state that carries the load along P(t) with no rope transient, and its holding force.

        The configuration is the paper's inverse kinematics (s. 4.2) of P,
        with each winch coordinate shortened by the rope's stretch under the
        rigid model's tension there: l_i = EA d_i / (EA + T_i), d_i the
        tip-to-load distance, T_i = -tau_l_i of the rigid inverse dynamics
        at (P, P_dot, P_ddot) (static tensions for a load at rest), and
        l_dot_i = d_dot_i EA / (EA + T_i) (the stretch held at T_i).

        Returns
        -------
        (state, tau) : (ElasticState, (dof,) or (N, dof))
            tau is the generalized force that holds this motion instantaneously:
            the rigid inverse dynamics with the winch entries
            m_w l_ddot_i - T_i - sigma_i (s. 10.3).  For a load at rest the
            state is a static equilibrium of the elastic plant under tau.
        """
        q, qd, qdd = self.joint_trajectory(P, P_dot, P_ddot)
        b = np.ndim(q) == 2
        q2, qd2, qdd2 = np.atleast_2d(q).copy(), np.atleast_2d(qd).copy(), np.atleast_2d(qdd)
        tau = np.atleast_2d(self.inverse_dynamics(q2, qd2, qdd2, payload_mass)).copy()
        T = -tau[:, 3:6]
        ea = self.params.rope_stiffness
        factor = ea / (ea + T)
        d = q2[:, 3:6].copy()
        q2[:, 3:6] = d * factor
        qd2[:, 3:6] = qd2[:, 3:6] * factor
        sigma = T**2 / (2.0 * ea)
        tau[:, 3:6] = self.params.winch_mass * qdd2[:, 3:6] * factor - T - sigma
        P2 = np.atleast_2d(np.asarray(P, dtype=float))
        Pd2 = np.zeros_like(P2) if P_dot is None else np.atleast_2d(np.asarray(P_dot, dtype=float))
        state = self._wrap(q2, qd2, P2.copy(), Pd2.copy(), b)
        return state, self._out(tau, b)

    # --------------------------------------------------------- rope modes
    def rope_mode_frequencies(self, q, P, payload_mass=None) -> np.ndarray:
        """Angular frequencies [rad/s] of the three linearised rope modes at (q, P), ascending (s. 10.7).

        With the plant's inertias M = diag(a_i, m_w, [c_i], m) and the rope
        stiffness K = sum_i k_i b_i b_i^T, b_i = d delta_i / dx (e_i on P, -1 on
        l_i, -rho_i e_i . n_i on phi_i, -e_i . dA_i/dl_ci on l_ci), the
        non-zero eigenvalues of M^-1 K are those of the 3 x 3 matrix
        sqrt(k_i k_j) b_i^T M^-1 b_j.  Geometric (tension) stiffness, about
        T/d ~ 1e3 N/m against k_i ~ 1e6 N/m, is left out.  (3,) or (N, 3).
        """
        q2, b = _as_batch(q, "q", self.dof)
        P2, _ = _as_batch(P, "P", 3)
        n = q2.shape[0]
        if P2.shape[0] != n:
            raise ValueError(f"P must hold one row per state of q ({n}), got {P2.shape}")
        m = self._mass(payload_mass, n)
        par = self.params
        tips = self.boom_tips(q2).reshape(n, 3, 3)
        r = P2[:, None, :] - tips
        e = r / np.linalg.norm(r, axis=2, keepdims=True)
        ang = par.home_headings[None, :] + q2[:, 0:3]
        nrm = np.stack([-np.sin(ang), np.cos(ang), np.zeros_like(ang)], axis=2)
        th, d1, a, cc = self._boom_inertias(q2)
        if self._actuated:
            u = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=2)
            L = par.boom_length
            dA_dlc = d1[..., None] * (-L * np.sin(th)[..., None] * u + L * np.cos(th)[..., None] * np.array([0, 0, 1.0]))
            boom_lc = (e * dA_dlc).sum(2) ** 2 / cc
        else:
            boom_lc = np.zeros((n, 3))
        rho = par.boom_length * np.cos(th) - par.boom_foot_offset
        boom_phi = (rho * (e * nrm).sum(2)) ** 2 / a
        k = par.rope_stiffness / q2[:, 3:6]
        G = np.einsum("nic,njc->nij", e, e) / m[:, None, None]
        G += np.einsum("ni,ij->nij", 1.0 / par.winch_mass + boom_phi + boom_lc, np.eye(3))
        sk = np.sqrt(k)
        G *= sk[:, :, None] * sk[:, None, :]
        w = np.sqrt(np.clip(np.linalg.eigvalsh(G), 0.0, None))
        return self._out(w, b)

    def plant_substeps(self, dt: float, q, P, payload_mass=None) -> int:
        """RK4 sub-steps per control step ``dt`` for the states (q, P): ceil(dt omega_max / 0.15) (s. 10.7).

        omega_max is the fastest rope mode (:meth:`rope_mode_frequencies`)
        over the given states; pass the states along a reference, or the one
        state to be stepped.
        """
        w = np.asarray(self.rope_mode_frequencies(q, P, payload_mass))
        return substeps_for(float(dt), float(w.max()))

    def __repr__(self) -> str:
        p = self.params
        return (
            f"ElasticCPMMCModel(dof={self.dof}, payload_mass={p.payload_mass}, luffing={p.luffing!r}, "
            f"rope_stiffness={p.rope_stiffness}, rope_damping={p.rope_damping}, winch_mass={p.winch_mass})"
        )

