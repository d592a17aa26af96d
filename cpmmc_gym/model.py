"""The public, validated face of the CPMMC model: :class:`CPMMCModel`.

Every method accepts one state (``q`` of shape ``(dof,)``) or a batch
(``(N, dof)``) and returns results of matching rank.  All of them call the one
implementation of the equations in :mod:`cpmmc_gym.kinematics`,
:mod:`cpmmc_gym.dynamics` (M, C, G), :mod:`cpmmc_gym.closed_form` (forward
dynamics) and :mod:`cpmmc_gym.integrator`.  Batches of the forward dynamics
and of :meth:`CPMMCModel.step` run the threaded structure-of-arrays kernels:
the (N, dof) arrays are transposed to (dof, N) on the way in and out.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import get_num_threads, njit

from . import batch as _batch
from .errors import InfeasibleConfigurationError, WorkspaceError
from .closed_form import forward_dynamics_kernel, forward_dynamics_soa
from .integrator import rk4_step_kernel, rk4_step_soa
from .status import OK, OUTSIDE_WORKSPACE, status_message
from .params import CPMMCParams

__all__ = ["CPMMCModel", "status_message"]

def _as_batch(x, name: str, width: int) -> tuple[np.ndarray, bool]:
    """Validate ``x`` as (width,) or (N, width) finite floats; return 2-D array and batched flag."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape ({width},) or (N, {width})") from exc
    if a.ndim == 1 and a.shape[0] == width:
        batched = False
        a = a[None, :]
    elif a.ndim == 2 and a.shape[1] == width and a.shape[0] > 0:
        batched = True
    else:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {a.shape}")
    if not _all_finite(a):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} must be finite; got {a[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return _kernel_input(a), batched


def _kernel_input(a: np.ndarray) -> np.ndarray:
    """The float64 array ``a`` as a C-contiguous, writable array (copied only if it is not one).

    numba compiles a kernel once per argument type, and a read-only array is
    another type than a writable one: inputs of both kinds (a user's array, a
    read-only reference row) would compile every kernel they reach twice.
    The kernels never write their inputs; one kind is all that matters.
    Every caller has made ``a`` float64 already (``np.asarray(..., dtype=np.float64)``).
    """
    flags = a.flags
    if flags.c_contiguous and flags.writeable:
        return a
    return np.array(a, order="C")


@njit(cache=True)
def _all_finite(a) -> bool:
    """All entries finite (a compiled loop: cheaper than np.isfinite(a).all() on small arrays)."""
    for x in a.flat:
        if not math.isfinite(x):
            return False
    return True


def _soa(a: np.ndarray) -> np.ndarray:
    """(N, dof) -> contiguous (dof, N), the layout of the batch kernels."""
    return np.ascontiguousarray(a.T)


def _check_status(status: np.ndarray, what: str, batched: bool, error=InfeasibleConfigurationError) -> None:
    bad = np.flatnonzero(status != OK)
    if bad.size:
        i = int(bad[0])
        code = int(status[i])
        where = f" (state {i} of the batch)" if batched else ""
        cls = WorkspaceError if code == OUTSIDE_WORKSPACE else error
        message = status_message(code)
        if cls is WorkspaceError and code != OUTSIDE_WORKSPACE:
            # inverse kinematics: the configuration reaching the target is singular or infeasible
            message = f"{status_message(OUTSIDE_WORKSPACE)}: no regular hanging configuration reaches it ({message})"
        raise cls(f"{what}: {message}{where}", code, i if batched else None)


class CPMMCModel:
    """Kinematics and Lagrange dynamics of the three-crane CPMMC (MODEL.md s. 4-6).

    Parameters
    ----------
    params : CPMMCParams, optional
        Physical parameters and modelling choices; default Table 1, 3 t,
        fixed luffing (the paper's 6-input case study).  With
        ``cable="elastic"`` the constructor returns an
        :class:`cpmmc_gym.elastic_model.ElasticCPMMCModel`: this class's
        methods are then the rigid nominal model, and the elastic plant's
        own methods are added (docs/model.md s. 10).

    Notes
    -----
    Generalized coordinates, in this order everywhere:
    ``[phi_1, phi_2, phi_3, l_1, l_2, l_3]`` (fixed luffing) and
    ``[..., l_c1, l_c2, l_c3]`` (actuated luffing); units rad and m.
    Generalized forces tau are conjugate: slewing torque [N m], winch force
    along the cable [N, positive pays cable out], cylinder force [N].

    Examples
    --------
    >>> model = CPMMCModel(CPMMCParams(payload_mass=3000.0, luffing="fixed"))
    >>> q = model.inverse_kinematics([10.0, 5.77, 6.0])
    >>> tau = model.gravity_vector(q)          # holds the load still
    """

    def __new__(cls, params: CPMMCParams | None = None):
        # the elastic plant (docs/model.md s. 10) is a CPMMCModel with the plant methods added
        if cls is CPMMCModel and isinstance(params, CPMMCParams) and params.elastic:
            from .elastic_model import ElasticCPMMCModel

            cls = ElasticCPMMCModel
        return super().__new__(cls)

    def __init__(self, params: CPMMCParams | None = None):
        self.params = params if params is not None else CPMMCParams()
        if not isinstance(self.params, CPMMCParams):
            raise ValueError(f"params must be a CPMMCParams, got {type(self.params).__name__}")
        self._p = self.params.vector()
        self._actuated = self.params.luffing == "actuated"
        self._default_mass = np.array([self.params.payload_mass])
        self._zero_disturbance: dict[int, np.ndarray] = {}  # zeros, by sample count (never written)

    # ------------------------------------------------------------------ basics
    @property
    def dof(self) -> int:
        """Number of generalized coordinates (6 or 9)."""
        return self.params.dof

    @property
    def payload_mass(self) -> float:
        """Load mass m [kg]."""
        return self.params.payload_mass

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of q's entries, in order."""
        names = ("phi_1", "phi_2", "phi_3", "l_1", "l_2", "l_3")
        return names + (("l_c1", "l_c2", "l_c3") if self._actuated else ())

    @property
    def coordinate_units(self) -> tuple[str, ...]:
        """Units of q's entries (rad for slewing, m for cables and cylinders)."""
        return ("rad",) * 3 + ("m",) * (self.dof - 3)

    @property
    def force_units(self) -> tuple[str, ...]:
        """Units of tau's entries (N m for slewing torques, N for winch and cylinder forces)."""
        return ("N m",) * 3 + ("N",) * (self.dof - 3)

    def _mass(self, payload_mass, n: int) -> np.ndarray:
        if payload_mass is None:
            return self._default_mass if n == 1 else np.full(n, self.params.payload_mass)
        m = np.asarray(payload_mass, dtype=np.float64)
        m = np.broadcast_to(m, (n,)) if m.ndim == 0 or m.shape == (n,) else None
        if m is None or not (np.isfinite(m).all() and (m > 0).all()):
            raise ValueError(f"payload_mass must be a finite positive scalar or shape ({n},) array [kg]")
        return _kernel_input(m)

    def _state_and_force(self, q, qdot, tau):
        """Validated (N, dof) q, qdot, tau of one shape, and the batched flag of q."""
        q2, b = _as_batch(q, "q", self.dof)
        v2, _ = _as_batch(qdot, "qdot", self.dof)
        t2, _ = _as_batch(tau, "tau", self.dof)
        if not (v2.shape == q2.shape == t2.shape):
            raise ValueError(f"q, qdot and tau must share one shape, got {q2.shape}, {v2.shape}, {t2.shape}")
        return q2, v2, t2, b

    @staticmethod
    def _out(a: np.ndarray, batched: bool) -> np.ndarray:
        return a if batched else a[0]

    # ------------------------------------------------------------- kinematics
    def boom_tips(self, q) -> np.ndarray:
        """Boom tips A_i (eqs. 11-14): (3, 3), one row per crane, or (N, 3, 3)."""
        q2, b = _as_batch(q, "q", self.dof)
        tips = np.empty((q2.shape[0], 3, 3))
        _batch.boom_tips_batch(q2, self._p, self._actuated, tips)
        if not np.isfinite(tips).all():
            raise InfeasibleConfigurationError(
                "q: cylinder length l_c outside its geometric range", OUTSIDE_WORKSPACE
            )
        return self._out(tips, b)

    def forward_kinematics(self, q) -> np.ndarray:
        """Load position P = FK(q) (eqs. 15-31), the hanging trilateration root. (3,) or (N, 3) [m].

        Raises
        ------
        InfeasibleConfigurationError
            No real root, tips collinear, or load (nearly) in the tips' plane.
        """
        q2, b = _as_batch(q, "q", self.dof)
        P = np.empty((q2.shape[0], 3))
        st = np.empty(q2.shape[0], dtype=np.int64)
        _batch.forward_kinematics_batch(q2, self._p, self._actuated, P, st)
        _check_status(st, "forward_kinematics(q)", b)
        return self._out(P, b)

    def joint_trajectory(self, P, P_dot=None, P_ddot=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The paper's constrained inverse kinematics with exact derivatives (eqs. 32-35).

        Parameters
        ----------
        P, P_dot, P_ddot : (3,) or (N, 3)
            Load position [m], velocity [m/s] and acceleration [m/s^2];
            derivatives default to zero.

        Returns
        -------
        q, q_dot, q_ddot : (dof,) or (N, dof)

        Raises
        ------
        WorkspaceError
            A boom cannot reach, a cable would have non-positive length, or the
            load would not hang below the tips.
        """
        P2, b = _as_batch(P, "P", 3)
        n = P2.shape[0]
        Pd = np.zeros_like(P2) if P_dot is None else _as_batch(P_dot, "P_dot", 3)[0]
        Pdd = np.zeros_like(P2) if P_ddot is None else _as_batch(P_ddot, "P_ddot", 3)[0]
        if Pd.shape != P2.shape or Pdd.shape != P2.shape:
            raise ValueError(f"P_dot and P_ddot must have the shape of P, {P2.shape}")
        q = np.empty((n, self.dof))
        qd = np.empty((n, self.dof))
        qdd = np.empty((n, self.dof))
        st = np.empty(n, dtype=np.int64)
        _batch.inverse_kinematics_batch(P2, Pd, Pdd, self._p, self._actuated, q, qd, qdd, st)
        _check_status(st, "inverse_kinematics(P)", b, error=WorkspaceError)
        return self._out(q, b), self._out(qd, b), self._out(qdd, b)

    def inverse_kinematics(self, P) -> np.ndarray:
        """q = IK(P), the paper's constrained solution (eqs. 32-35). (dof,) or (N, dof)."""
        return self.joint_trajectory(P)[0]

    def _load_kinematics(self, q, qdot):
        q2, b = _as_batch(q, "q", self.dof)
        if qdot is None:
            v2 = np.zeros_like(q2)
        else:
            v2, _ = _as_batch(qdot, "qdot", self.dof)
            if v2.shape != q2.shape:
                raise ValueError(f"qdot must have the shape of q, {q2.shape}, got {v2.shape}")
        n = q2.shape[0]
        P = np.empty((n, 3))
        Pd = np.empty((n, 3))
        J = np.empty((n, 3, self.dof))
        Jd = np.empty((n, 3, self.dof))
        st = np.empty(n, dtype=np.int64)
        _batch.load_kinematics_batch(q2, v2, self._p, self._actuated, P, Pd, J, Jd, st)
        _check_status(st, "load kinematics at q", b)
        return b, P, Pd, J, Jd

    def load_jacobian(self, q) -> np.ndarray:
        """J(q) = dP/dq, with P_dot = J q_dot (MODEL.md s. 4, eq. 36). (3, dof) or (N, 3, dof)."""
        b, _, _, J, _ = self._load_kinematics(q, None)
        return self._out(J, b)

    def load_jacobian_derivative(self, q, qdot) -> np.ndarray:
        """Jdot(q, q_dot), so P_ddot = J q_ddot + Jdot q_dot. (3, dof) or (N, 3, dof)."""
        b, _, _, _, Jd = self._load_kinematics(q, qdot)
        return self._out(Jd, b)

    def load_velocity(self, q, qdot) -> np.ndarray:
        """P_dot = J(q) q_dot [m/s]. (3,) or (N, 3)."""
        b, _, Pd, _, _ = self._load_kinematics(q, qdot)
        return self._out(Pd, b)

    def load_acceleration(self, q, qdot, qddot) -> np.ndarray:
        """P_ddot = J q_ddot + Jdot q_dot [m/s^2]. (3,) or (N, 3)."""
        b, _, _, J, Jd = self._load_kinematics(q, qdot)
        a2, _ = _as_batch(qddot, "qddot", self.dof)
        v2, _ = _as_batch(qdot, "qdot", self.dof)
        acc = np.einsum("nij,nj->ni", J, a2) + np.einsum("nij,nj->ni", Jd, v2)
        return self._out(acc, b)

    # --------------------------------------------------------------- dynamics
    def dynamics_terms(self, q, qdot, payload_mass=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, G) at once: mass matrix, Christoffel Coriolis matrix, gravity vector."""
        q2, b = _as_batch(q, "q", self.dof)
        v2, _ = _as_batch(qdot, "qdot", self.dof)
        if v2.shape != q2.shape:
            raise ValueError(f"qdot must have the shape of q, {q2.shape}, got {v2.shape}")
        n, d = q2.shape
        m = self._mass(payload_mass, n)
        M = np.empty((n, d, d))
        C = np.empty((n, d, d))
        G = np.empty((n, d))
        P = np.empty((n, 3))
        Pd = np.empty((n, 3))
        J = np.empty((n, 3, d))
        Jd = np.empty((n, 3, d))
        st = np.empty(n, dtype=np.int64)
        _batch.dynamics_terms_batch(q2, v2, m, self._p, self._actuated, M, C, G, P, Pd, J, Jd, st)
        _check_status(st, "dynamics at q", b)
        return self._out(M, b), self._out(C, b), self._out(G, b)

    def mass_matrix(self, q, payload_mass=None) -> np.ndarray:
        """M(q) = m J^T J + boom and turret inertias (eqs. 42-50). (dof, dof) or (N, dof, dof) [kg, kg m^2]."""
        return self.dynamics_terms(q, np.zeros_like(np.asarray(q, dtype=float)), payload_mass)[0]

    def coriolis_matrix(self, q, qdot, payload_mass=None) -> np.ndarray:
        """C(q, q_dot) in Christoffel form, so Mdot - 2C is skew-symmetric. (dof, dof) or (N, dof, dof)."""
        return self.dynamics_terms(q, qdot, payload_mass)[1]

    def gravity_vector(self, q, payload_mass=None) -> np.ndarray:
        """G(q) = dV/dq (eqs. 39, 54). (dof,) or (N, dof) [N m, N]."""
        return self.dynamics_terms(q, np.zeros_like(np.asarray(q, dtype=float)), payload_mass)[2]

    def forward_dynamics(self, q, qdot, tau, payload_mass=None) -> np.ndarray:
        """q_ddot = M^{-1} (tau - C q_dot - G), by the closed form (docs/model.md s. 5). (dof,) or (N, dof)."""
        q2, v2, t2, b = self._state_and_force(q, qdot, tau)
        n = q2.shape[0]
        m = self._mass(payload_mass, n)
        if not b:
            a = np.empty(self.dof)
            code = forward_dynamics_kernel(q2[0], v2[0], t2[0], m[0], self._p, self._actuated, a)
            if code != OK:
                _check_status(np.array([code]), "forward_dynamics", b)
            return a
        a = np.empty((self.dof, n))
        st = np.empty(n, dtype=np.int64)
        forward_dynamics_soa(_soa(q2), _soa(v2), _soa(t2), m, self._p, self._actuated, a, st)
        _check_status(st, "forward_dynamics", b)
        return a.T.copy()

    def inverse_dynamics(self, q, qdot, qddot, payload_mass=None) -> np.ndarray:
        """tau = M q_ddot + C q_dot + G. (dof,) or (N, dof)."""
        M, C, G = self.dynamics_terms(q, qdot, payload_mass)
        a2, b = _as_batch(qddot, "qddot", self.dof)
        v2, _ = _as_batch(qdot, "qdot", self.dof)
        M = M.reshape(-1, self.dof, self.dof)
        C = C.reshape(-1, self.dof, self.dof)
        tau = np.einsum("nij,nj->ni", M, a2) + np.einsum("nij,nj->ni", C, v2) + G.reshape(-1, self.dof)
        return self._out(tau, b)

    def energy(self, q, qdot, payload_mass=None) -> tuple[float, float] | tuple[np.ndarray, np.ndarray]:
        """(kinetic, potential) energy [J]: K = 1/2 q_dot^T M q_dot, V = m g Z + sum m_L g l_g sin(theta)."""
        q2, b = _as_batch(q, "q", self.dof)
        v2, _ = _as_batch(qdot, "qdot", self.dof)
        M = self.mass_matrix(q2, payload_mass)
        K = 0.5 * np.einsum("ni,nij,nj->n", v2, M, v2)
        P = self.forward_kinematics(q2)
        V = np.empty(q2.shape[0])
        _batch.potential_energy_batch(q2, P, self._mass(payload_mass, q2.shape[0]), self._p, self._actuated, V)
        return (K, V) if b else (float(K[0]), float(V[0]))

    # ------------------------------------------------------ reported quantities
    def cable_tensions(self, tau) -> np.ndarray:
        """T_i = -tau_{l_i} (MODEL.md s. 6): the total generalized force on the cables [N].

        Pass the *total* generalized force (control plus disturbance); a
        negative tension means the rigid-cable model is invalid (slack).
        """
        t2, b = _as_batch(tau, "tau", self.dof)
        return self._out(-t2[:, 3:6].copy(), b)

    def lateral_forces(self, q, tensions) -> np.ndarray:
        """Force of cable i on boom tip i normal to the boom's vertical plane [N] (Figs. 24-25).

        F_lat,i = T_i (P - A_i)/l_i . n_i, n_i = e_z x u_i.  (3,) or (N, 3).
        """
        q2, b = _as_batch(q, "q", self.dof)
        T2, _ = _as_batch(tensions, "tensions", 3)
        if T2.shape[0] != q2.shape[0]:
            raise ValueError(f"tensions must have one row per state of q ({q2.shape[0]}), got {T2.shape}")
        lat = np.empty((q2.shape[0], 3))
        st = np.empty(q2.shape[0], dtype=np.int64)
        _batch.lateral_forces_batch(q2, T2, self._p, self._actuated, lat, st)
        _check_status(st, "lateral_forces at q", b)
        return self._out(lat, b)

    def actuator_powers(self, tau, qdot) -> np.ndarray:
        """Mechanical power of each actuator, tau_j q_dot_j [W] (Figs. 32-33)."""
        t2, b = _as_batch(tau, "tau", self.dof)
        v2, _ = _as_batch(qdot, "qdot", self.dof)
        return self._out(t2 * v2, b)

    # ------------------------------------------------------------ integration
    def step(
        self,
        q,
        qdot,
        tau,
        dt: float,
        n_substeps: int = 1,
        disturbance: np.ndarray | Callable[[float], np.ndarray] | None = None,
        t0: float = 0.0,
        payload_mass=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Integrate one control step with RK4 sub-steps (:mod:`cpmmc_gym.integrator`).

        Parameters
        ----------
        q, qdot, tau : (dof,) or (N, dof)
            State at t0 and the generalized force held over the step.
        dt : float
            Control step [s], > 0.
        n_substeps : int
            RK4 steps per control step, >= 1.
        disturbance : array or callable, optional
            tau_dist sampled at the 2 n_substeps + 1 half-sub-step instants,
            shape (2 n + 1, dof) or (N, 2 n + 1, dof), or a callable
            ``f(t) -> (dof,)`` evaluated at those instants from ``t0``.

        Raises
        ------
        InfeasibleConfigurationError
            The step left the model's validity (no hanging configuration,
            singular geometry, non-finite state).
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        if not (isinstance(n_substeps, (int, np.integer)) and n_substeps >= 1):
            raise ValueError(f"n_substeps must be an integer >= 1, got {n_substeps!r}")
        q2, v2, t2, b = self._state_and_force(q, qdot, tau)
        n = q2.shape[0]
        rows = 2 * n_substeps + 1
        if disturbance is None:
            dist = self._zero_disturbance.get(rows)
            if dist is None:
                dist = self._zero_disturbance.setdefault(rows, np.zeros((1, rows, self.dof)))
        elif callable(disturbance):
            times = t0 + np.arange(rows) * (dt / (2 * n_substeps))
            dist = np.asarray([disturbance(t) for t in times], dtype=np.float64)[None]
        else:
            dist = np.asarray(disturbance, dtype=np.float64)
            if dist.ndim == 2:
                dist = dist[None]
        if dist.shape[1:] != (rows, self.dof) or dist.shape[0] not in (1, n) or not _all_finite(dist):
            raise ValueError(
                f"disturbance must be finite with shape ({rows}, {self.dof}) or ({n}, {rows}, {self.dof}), "
                f"got {dist.shape}"
            )
        dist = _kernel_input(dist)
        m = self._mass(payload_mass, n)
        if not b:
            qo = np.empty(self.dof)
            vo = np.empty(self.dof)
            code = rk4_step_kernel(q2[0], v2[0], t2[0], dist[0], m[0], self._p, self._actuated,
                                   float(dt), int(n_substeps), qo, vo)
            if code != OK:
                _check_status(np.array([code]), "step", b)
            return qo, vo
        if disturbance is None:
            dist_soa = None
        elif dist.shape[0] == 1:
            # for N = 1 broadcast_to's read-only view is already contiguous: _kernel_input copies it
            dist_soa = _kernel_input(np.broadcast_to(dist[0][:, :, None], (rows, self.dof, n)))
        else:
            dist_soa = _kernel_input(dist.transpose(1, 2, 0))
        qo = np.empty((self.dof, n))
        vo = np.empty((self.dof, n))
        st = np.empty(n, dtype=np.int64)
        rk4_step_soa(_soa(q2), _soa(v2), _soa(t2), dist_soa, m, self._p, self._actuated,
                     float(dt), int(n_substeps), qo, vo, st, get_num_threads())
        _check_status(st, "step", b)
        return qo.T.copy(), vo.T.copy()

    def __repr__(self) -> str:
        return f"CPMMCModel(dof={self.dof}, payload_mass={self.payload_mass}, luffing={self.params.luffing!r})"
