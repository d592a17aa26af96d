"""Unmodelled actuator effects of a real crane: friction and first-order lag (docs/model.md s. 13).

The paper's plant takes the commanded generalized force as the force on the
joints.  A real crane's drives do not: the slewing bearings and winches have
friction, and every drive (slewing motor, winch, luffing cylinder) follows its
command with a lag.  This module adds both, per env, to a batch of N envs, as
a map from the command (already clipped to the action limits) and the
step-start joint velocities to the generalized force the plant integrates
over one control step.  The nominal model that controllers are given knows
none of it; it is a model error of the benchmark, not part of the plant
equations.

Pure numpy, no numba, and not imported by ``import cpmmc_gym``: import it as
``from cpmmc_gym.actuators import ActuatorDynamics, ActuatorState``.

Every choice below is the project's; the paper is silent on all of it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["ActuatorDynamics", "ActuatorState"]

# Time constants below this are treated as 0 (tau = u exactly), so T -> 0 never divides by ~0.
_LAG_EPS = 1e-12

# (field, upper bound, unit, lower bound exclusive?)
_BOUNDS = {
    "slewing_coulomb_friction": (2e4, "N m", False),
    "slewing_viscous_friction": (1e5, "N m s/rad", False),
    "winch_coulomb_friction": (2e4, "N", False),
    "winch_viscous_friction": (1e5, "N s/m", False),
    "slewing_lag": (1.0, "s", False),
    "winch_lag": (1.0, "s", False),
    "cylinder_lag": (1.0, "s", False),
    "friction_velocity": (1.0, "rad/s or m/s", True),
}


def _fmt(x: float) -> str:
    return f"{x:g}"


def _check_dof(dof) -> int:
    if isinstance(dof, bool) or not isinstance(dof, numbers.Integral) or int(dof) not in (6, 9):
        raise ValueError(f"dof must be 6 or 9, got {dof!r}")
    return int(dof)


@dataclass(frozen=True)
class ActuatorDynamics:
    """Unmodelled actuator effects of a real crane (docs/model.md s. 13): friction and first-order lag.

    Fields (all >= 0; the defaults are the identity, i.e. the paper's ideal actuators):

    - ``slewing_coulomb_friction`` F_c [N m] and ``slewing_viscous_friction`` F_v
      [N m s/rad]: friction of each slewing bearing, on phi_i.
    - ``winch_coulomb_friction`` [N] and ``winch_viscous_friction`` [N s/m]:
      friction of each winch, expressed at the cable, on l_i.
    - ``slewing_lag``, ``winch_lag``, ``cylinder_lag`` T [s]: time constant of the
      first-order lag T dtau/dt = tau_cmd - tau of each drive.  ``cylinder_lag``
      acts only in the 9-input model; the cylinders have no friction here (a
      hydraulic cylinder's friction is small next to the boom's weight it
      carries and is a property of the hydraulics we do not model).
    - ``friction_velocity`` v_eps [rad/s or m/s]: regularisation velocity of the
      Coulomb term, F_c tanh(qdot / v_eps).

    Bounds: Coulomb <= 2e4, viscous <= 1e5, lags <= 1 s, friction_velocity in (0, 1].
    Every field is stored as a float.
    """

    slewing_coulomb_friction: float = 0.0  # N m, each slewing bearing
    slewing_viscous_friction: float = 0.0  # N m s/rad
    winch_coulomb_friction: float = 0.0  # N, each winch, at the cable
    winch_viscous_friction: float = 0.0  # N s/m
    slewing_lag: float = 0.0  # s, time constant T of T dtau/dt = tau_cmd - tau
    winch_lag: float = 0.0  # s
    cylinder_lag: float = 0.0  # s (9-input model only; cylinders have no friction here)
    # rad/s or m/s, regularisation of Coulomb friction.  0.01: the force is held over a 10 ms step and the
    # friction is evaluated at its start, so the Coulomb slope F_c / v_eps acts as an explicit damper, stable
    # (no chatter about qdot = 0) while F_c dt / (v_eps m_eff) < 2: at v_eps = 0.01 that holds for the sampled
    # winch friction up to 1 kN on loads from 2 t (0.5) and for the slewing bearings (J_eff >~ 1e4 kg m^2)
    friction_velocity: float = 0.01

    def __post_init__(self) -> None:
        for name, (hi, unit, open_low) in _BOUNDS.items():
            x = getattr(self, name)
            lo_br = "(" if open_low else "["
            rng = f"{lo_br}0, {_fmt(hi)}] {unit}"
            ok = isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))
            if ok:
                xf = float(x)
                ok = math.isfinite(xf) and (xf > 0.0 if open_low else xf >= 0.0) and xf <= hi
            if not ok:
                raise ValueError(f"ActuatorDynamics.{name} must be a number in {rng}, got {x!r}")
            object.__setattr__(self, name, xf)

    @property
    def is_identity(self) -> bool:
        """True when all friction and lag fields are 0 (``friction_velocity`` is then irrelevant)."""
        return all(getattr(self, n) == 0.0 for n in _BOUNDS if n != "friction_velocity")

    def to_dict(self) -> dict:
        """All fields as a plain dict of floats (JSON-serialisable)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "ActuatorDynamics":
        """Inverse of :meth:`to_dict`; missing keys take the defaults, unknown keys raise ValueError."""
        if not isinstance(d, Mapping):
            raise ValueError(f"ActuatorDynamics.from_dict needs a mapping, got {type(d).__name__}")
        allowed = [f.name for f in fields(cls)]
        unknown = sorted(str(k) for k in d if k not in allowed)
        if unknown:
            raise ValueError(
                f"ActuatorDynamics.from_dict: unknown key(s) {unknown}; allowed keys are {allowed}"
            )
        return cls(**dict(d))

    def vectors(self, dof: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(coulomb (dof,), viscous (dof,), lag (dof,)) in the order of q.

        Order: slewing x3, winch x3, then (dof = 9) cylinder x3, whose friction entries are 0.
        """
        dof = _check_dof(dof)
        coulomb = np.zeros(dof)
        viscous = np.zeros(dof)
        lag = np.zeros(dof)
        coulomb[0:3] = self.slewing_coulomb_friction
        coulomb[3:6] = self.winch_coulomb_friction
        viscous[0:3] = self.slewing_viscous_friction
        viscous[3:6] = self.winch_viscous_friction
        lag[0:3] = self.slewing_lag
        lag[3:6] = self.winch_lag
        if dof == 9:
            lag[6:9] = self.cylinder_lag
        return coulomb, viscous, lag


def _lag_coefficients(lag: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(mean, decay) of a first-order lag over a step dt under a zero-order-hold command.

    decay = exp(-dt/T) and mean = (T/dt)(1 - exp(-dt/T)) = -expm1(-x)/x with x = dt/T
    (expm1 keeps it accurate for small x, where it tends to 1 - x/2).  T < 1e-12 s
    is treated as T = 0: mean = decay = 0, so tau = u exactly.
    """
    lag = np.asarray(lag, dtype=np.float64)
    mean = np.zeros_like(lag)
    decay = np.zeros_like(lag)
    pos = lag >= _LAG_EPS
    x = dt / lag[pos]
    decay[pos] = np.exp(-x)
    mean[pos] = -np.expm1(-x) / x
    return mean, decay


class ActuatorState:
    """The lag state and friction of N envs' actuators, advanced once per control step.

    Per env i and joint j the generalized force on the joint over the control step
    [t_k, t_k + dt] is

        tau_joint = tau_mean - f(qdot_k),
        tau_mean  = u + (tau_k - u) (T/dt)(1 - exp(-dt/T)),
        tau_{k+1} = u + (tau_k - u) exp(-dt/T),
        f(qdot)   = F_c tanh(qdot / v_eps) + F_v qdot,

    where u is the command (held over the step, the env's zero-order hold).

    - **Lag.**  T dtau/dt = u - tau solved exactly over the step:
      tau(t_k + s) = u + (tau_k - u) exp(-s/T).  The env integrates a force held
      constant over the step, so we hand it the *step mean* of tau(t): the
      impulse over each step is then exact (only its distribution within the
      step is lost), and the state advances exactly.  T = 0 (or T < 1e-12 s)
      gives tau = u exactly; the mean uses -expm1(-dt/T) for accuracy at small dt/T.
    - **Start of a trial.**  The cranes hold the load before the trial starts, so
      the drives start in steady state with the trial's first command: after
      :meth:`reset`, the first :meth:`apply` sets tau_k = u before stepping (a lag
      state of 0 would drop the load).
    - **Friction** on the slewing joints and winches (not on the cylinders),
      evaluated at the step-start velocity qdot_k (the only velocity known before
      the step; the env holds the force over the step) and subtracted from the
      lagged drive force.  The Coulomb term is regularised with tanh(qdot/v_eps):
      a sign(qdot) force held over a 10 ms step would chatter around qdot = 0 and
      could overshoot the sticking state; the tanh is smooth and passes through 0.
      Friction never adds energy: f(qdot) qdot >= 0 for every qdot.  Friction is
      not a limit on the force: it is applied after the command's clipping, so the
      joint force is the clipped command less friction.

    Parameters are (N, dof) arrays; :meth:`apply` is vectorised over envs.  A fresh
    state has every env at the identity and uninitialised (as after :meth:`reset`).
    :meth:`configure` does not reset the lag state; an env calls ``configure`` and
    then ``reset`` at the start of a trial.  Non-finite commands or velocities are
    not checked; they propagate to the output (the env's validity check reports them).
    """

    def __init__(self, dof: int, num_envs: int, dt: float):
        self.dof = _check_dof(dof)
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if isinstance(dt, bool) or not isinstance(dt, numbers.Real) or not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
        self.num_envs = int(num_envs)
        self.dt = float(dt)
        n, d = self.num_envs, self.dof
        self._coulomb = np.zeros((n, d))
        self._viscous = np.zeros((n, d))
        self._v_eps = np.full((n, 1), ActuatorDynamics().friction_velocity)
        self._mean = np.zeros((n, d))  # (T/dt)(1 - exp(-dt/T)); 0 for T = 0
        self._decay = np.zeros((n, d))  # exp(-dt/T); 0 for T = 0
        self._tau = np.full((n, d), np.nan)  # lag state tau_k; NaN while uninitialised
        self._fresh = np.ones(n, dtype=bool)  # uninitialised: the next apply starts in steady state
        self._env_active = np.zeros(n, dtype=bool)
        self._any_active = False  # _env_active.any(), kept by configure: the envs read it every step
        self._dynamics: list[ActuatorDynamics] = [ActuatorDynamics()] * n
        self._buf = np.empty((n, d))  # scratch for the full-batch path

    # ------------------------------------------------------------------ indices
    def _index(self, index) -> np.ndarray:
        """int, int array or bool mask (N,) -> sorted-as-given unique int array."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            if idx.shape != (self.num_envs,):
                raise ValueError(f"a boolean index must have shape ({self.num_envs},), got {idx.shape}")
            return np.flatnonzero(idx)
        if not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"index must be an int, an int array or a bool mask, got {index!r}")
        idx = np.atleast_1d(idx).astype(np.intp, copy=False)
        if idx.ndim != 1:
            raise ValueError(f"index must be 1-D, got shape {idx.shape}")
        if idx.size and (idx.min() < -self.num_envs or idx.max() >= self.num_envs):
            raise ValueError(f"index out of range for {self.num_envs} envs: {index!r}")
        idx = np.where(idx < 0, idx + self.num_envs, idx)
        if np.unique(idx).size != idx.size:
            raise ValueError(f"index has repeated envs: {index!r}")
        return idx

    # ------------------------------------------------------------------ config
    def configure(self, index, dynamics: ActuatorDynamics) -> None:
        """Set env(s) ``index`` (int, int array or bool mask) to ``dynamics``; the lag state is kept."""
        if not isinstance(dynamics, ActuatorDynamics):
            raise ValueError(f"dynamics must be an ActuatorDynamics, got {type(dynamics).__name__}")
        idx = self._index(index)
        coulomb, viscous, lag = dynamics.vectors(self.dof)
        mean, decay = _lag_coefficients(lag, self.dt)
        self._coulomb[idx] = coulomb
        self._viscous[idx] = viscous
        self._v_eps[idx] = dynamics.friction_velocity
        self._mean[idx] = mean
        self._decay[idx] = decay
        # Active when anything acts in this dof (a cylinder lag does nothing in the 6-input model).
        self._env_active[idx] = bool(np.any(coulomb) or np.any(viscous) or np.any(lag >= _LAG_EPS))
        self._any_active = bool(self._env_active.any())
        for i in idx:
            self._dynamics[i] = dynamics

    def dynamics(self, i: int) -> ActuatorDynamics:
        """The ActuatorDynamics env ``i`` is configured with."""
        return self._dynamics[int(self._index(i)[0])]

    def reset(self, index) -> None:
        """Start a new trial in env(s) ``index``: the lag state becomes uninitialised.

        The next :meth:`apply` of these envs starts their drives in steady state
        with that step's command (tau_k = u).
        """
        idx = self._index(index)
        self._fresh[idx] = True
        self._tau[idx] = np.nan

    @property
    def active(self) -> bool:
        """Whether any env has a non-identity configuration (the envs skip :meth:`apply` when False)."""
        return self._any_active

    @property
    def lag_state(self) -> np.ndarray:
        """A copy of the lag state tau_k (N, dof) [N m, N]; NaN rows are uninitialised envs."""
        return self._tau.copy()

    # ------------------------------------------------------------------ step
    def apply(self, command: np.ndarray, qdot: np.ndarray, index=None) -> np.ndarray:
        """The generalized force on the joints over this control step; advances the lag state.

        ``command`` (N, dof), or (len(index), dof) with ``index``: the command, already
        clipped to the action limits [N m, N].  ``qdot`` (same shape): the joint
        velocities at the step's start [rad/s, m/s].  With a scalar int ``index``,
        (dof,) arrays are accepted too and a (dof,) array is returned.  Returns a new
        float64 array of the command's shape; only the envs in ``index`` are advanced.
        """
        scalar = index is not None and np.ndim(index) == 0 and not isinstance(index, (bool, np.bool_))
        idx = None if index is None else self._index(index)
        k = self.num_envs if idx is None else idx.size
        expected = (k, self.dof)
        u = np.asarray(command, dtype=np.float64)
        v = np.asarray(qdot, dtype=np.float64)
        squeeze = False
        if scalar and u.shape == (self.dof,) and v.shape == (self.dof,):
            u, v, squeeze = u[None, :], v[None, :], True
        if u.shape != expected:
            raise ValueError(f"command must have shape {expected}, got {u.shape}")
        if v.shape != expected:
            raise ValueError(f"qdot must have shape {expected}, got {v.shape}")

        if idx is None:
            tau, fresh = self._tau, self._fresh
            mean, decay = self._mean, self._decay
            coulomb, viscous, v_eps = self._coulomb, self._viscous, self._v_eps
            buf = self._buf
        else:
            tau, fresh = self._tau[idx], self._fresh[idx]
            mean, decay = self._mean[idx], self._decay[idx]
            coulomb, viscous, v_eps = self._coulomb[idx], self._viscous[idx], self._v_eps[idx]
            buf = np.empty(expected)

        # Steady-state start of a trial: tau_k = u.
        if fresh.any():
            np.copyto(tau, u, where=fresh[:, None])
            fresh[:] = False
        # Lag: diff = tau_k - u; out = u + diff*mean; tau_{k+1} = u + diff*decay.
        diff = np.subtract(tau, u)
        out = np.multiply(diff, mean)
        out += u
        np.multiply(diff, decay, out=tau)
        tau += u
        # Friction at the step-start velocity: out -= F_c tanh(v / v_eps) + F_v v.
        np.divide(v, v_eps, out=buf)
        np.tanh(buf, out=buf)
        buf *= coulomb
        out -= buf
        np.multiply(viscous, v, out=buf)
        out -= buf

        if idx is not None:
            self._tau[idx] = tau
            self._fresh[idx] = False
        return out[0] if squeeze else out
