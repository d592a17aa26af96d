"""PD tracking with model feedforward: the paper's baseline, and computed torque (docs/model.md s. 7)."""

from __future__ import annotations

import numpy as np

from .base import Controller, EnvContext, check_layout, gain_vector, joint_errors
from .feedforward import Feedforward

__all__ = ["PDController", "PlantGainSchedule", "paper_gains", "plant_scaled_gains", "GAIN_KINDS"]

#: Gain kinds of ``from_env``.
GAIN_KINDS = ("plant", "paper")


def paper_gains(dof: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 99: K_p0 = 2 K_d0 = diag(3000, 3000, 3000, 1500, 1500, 1500).

    The paper has no luffing cylinders in its case study; for the 9-input
    model we give the cylinders the cable gains (our choice, documented).
    """
    kp = np.array([3000.0] * 3 + [1500.0] * (dof - 3))
    return kp, kp / 2.0


def _check_positive(**values) -> None:
    for name, v in values.items():
        if not (isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


def plant_scaled_gains(
    model, omega: float = 2.0, zeta: float = 1.0, payload_mass: float | None = None, q0=None
) -> tuple[np.ndarray, np.ndarray]:
    """Gains scaled to the plant: K_p = omega^2 I_eff, K_d = 2 zeta omega I_eff per joint.

    I_eff is the diagonal of M at the pose ``q0`` (default: the start of the helix, theta =
    75 deg: slewing 2.19e4 kg m^2, boom plus turret, the load adding nothing
    to first order because each boom points at the load; cables 7.9e3-8.3e3
    kg for 3 t and 2.6e4-2.8e4 kg for 10 t, the load seen through the cable
    Jacobian), so every joint gets closed-loop natural frequency ~omega.  Choice (not the
    paper's): with the literal eq. 99 gains the loop is 0.37 rad/s (slewing) and
    0.44 rad/s (cables) for 3 t, against a 1.57 rad/s helix.

    Parameters
    ----------
    model : CPMMCModel
    omega : float
        Target natural frequency [rad/s], > 0.
    zeta : float
        Damping ratio, > 0.
    payload_mass : float, optional
        Payload [kg] the gains are tuned for; default the model's.  Pass the
        light-duty 3000 kg to run heavier loads with the same gains, as the
        paper does (one set of gains for the whole payload sweep).
    q0 : (dof,) array, optional
        Pose at which M is taken; ``from_env`` passes the env's q_d(0), so a
        user reference gets gains tuned at its own start.
    """
    from ..trajectory import HelixPath

    _check_positive(omega=omega, zeta=zeta)
    if q0 is None:
        q0 = model.inverse_kinematics(HelixPath().position(0.0))
    inertia = np.diag(model.mass_matrix(q0, payload_mass=payload_mass))
    return omega**2 * inertia, 2.0 * zeta * omega * inertia


class PlantGainSchedule:
    """:func:`plant_scaled_gains` for each env's load and reference start, memoised.

    Called at ``begin_trial`` with the reset's ``info``: the pose is the
    trial's q_d(0) (``info["q_desired"]`` at k = 0) and the load
    ``info["payload_mass"]``, so a vector env of N loads (or a task suite of
    N paths) gets N gain sets, each equal to the single env's.
    """

    def __init__(self, model, omega: float = 2.0, zeta: float = 1.0):
        _check_positive(omega=omega, zeta=zeta)
        self.model, self.omega, self.zeta = model, float(omega), float(zeta)
        self._memo: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, q0, payload_mass) -> tuple[np.ndarray, np.ndarray]:
        q0 = np.asarray(q0, dtype=np.float64)
        key = (float(payload_mass), q0.tobytes())
        gains = self._memo.get(key)
        if gains is None:
            if len(self._memo) > 4096:
                self._memo.clear()
            gains = plant_scaled_gains(self.model, self.omega, self.zeta, payload_mass=float(payload_mass), q0=q0)
            self._memo[key] = gains
        return gains


class PDController(Controller):
    """tau = tau_ff(q_d) + K_p e + K_d e_dot, e = q_d - q.

    With the same gains and feedforward this is exactly the first trial (j = 0)
    of :class:`~cpmmc_gym.controllers.RobustILC`: tau = T_{-1}(t) + K_p0 e +
    K_d0 e_dot, so the two differ only by learning.  With
    ``feedforward="inverse_dynamics"`` it is computed torque, PD plus the
    nominal model's inverse dynamics along q_d, the model-based reference
    (registered as ``"ct"``).  The command is returned unclipped (the env
    clips to its action limits).

    Parameters
    ----------
    model : CPMMCModel
        The env's model, for the feedforward and the gain schedule.
    kp, kd : (dof,) arrays
        Diagonal gains [N m/rad, N/m; N m s/rad, N s/m], used for every env
        unless ``gain_schedule`` retunes them.
    layout : dict
        The env's ``observation_structure``.
    feedforward : {"none", "gravity", "inverse_dynamics"}
        Model term along q_d (the ILC's T_{-1}).
    gain_schedule : callable, optional
        ``f(q0, payload_mass) -> (kp, kd)`` called at every ``begin_trial``
        with the trial's q_d(0) and load (e.g. :class:`PlantGainSchedule`);
        None: the fixed ``kp``, ``kd``.
    """

    def __init__(self, model, kp, kd, layout: dict, feedforward: str = "gravity", gain_schedule=None):
        self.model = model
        self.dof = model.dof
        self.kp = gain_vector("kp", kp, self.dof)
        self.kd = gain_vector("kd", kd, self.dof)
        self.layout = check_layout(layout)
        self.feedforward = Feedforward(model, feedforward)
        if gain_schedule is not None and not callable(gain_schedule):
            raise ValueError(f"gain_schedule must be None or a callable f(q0, payload_mass) -> (kp, kd), got {gain_schedule!r}")
        self.gain_schedule = gain_schedule
        self._kp_env = np.tile(self.kp, (1, 1))  # per-env gains, grown by index
        self._kd_env = np.tile(self.kd, (1, 1))

    @classmethod
    def from_paper(cls, model, layout: dict, feedforward: str = "gravity") -> "PDController":
        """Eq. 99 gains exactly."""
        kp, kd = paper_gains(model.dof)
        return cls(model, kp, kd, layout, feedforward)

    @classmethod
    def from_env(
        cls,
        env,
        gains: str = "plant",
        feedforward: str = "gravity",
        omega: float = 2.0,
        zeta: float = 1.0,
        gain_payload_mass: float | None = None,
    ) -> "PDController":
        """Build from an env (single or vector): ``gains="paper"`` (eq. 99) or ``"plant"``.

        ``"plant"``: :func:`plant_scaled_gains` with ``omega`` [rad/s] and
        ``zeta``.  With ``gain_payload_mass`` None the gains follow each env's
        load and reference start at every reset (:class:`PlantGainSchedule`);
        with a mass [kg] they are fixed, tuned for that load at the env's
        q_d(0) (the paper runs heavier loads with the light-duty gains).
        """
        ctx = EnvContext(env)
        if gains == "paper":
            return cls.from_paper(ctx.model, ctx.layout, feedforward)
        if gains != "plant":
            raise ValueError(f"gains must be one of {GAIN_KINDS}, got {gains!r}")
        kp, kd = plant_scaled_gains(ctx.model, omega=omega, zeta=zeta, payload_mass=gain_payload_mass, q0=ctx.initial_q)
        schedule = PlantGainSchedule(ctx.model, omega, zeta) if gain_payload_mass is None else None
        return cls(ctx.model, kp, kd, ctx.layout, feedforward, gain_schedule=schedule)

    # ------------------------------------------------------------ protocol
    def begin_trial(self, trial: int, info=None, index: int = 0) -> None:
        if self.gain_schedule is None or info is None:
            return
        self._reserve(index + 1)
        m = info.get("payload_mass", self.model.payload_mass)
        self._kp_env[index], self._kd_env[index] = self.gain_schedule(info["q_desired"], m)

    def act(self, obs, info, index: int = 0) -> np.ndarray:
        return self._command(obs, info, index)

    def act_batch(self, obs, info, indices=None) -> np.ndarray:
        idx = np.arange(np.shape(obs)[0]) if indices is None else np.asarray(indices)
        return self._command(obs, info, idx)

    def _command(self, obs, info, idx) -> np.ndarray:
        """The PD law for one env (``idx`` an int) or a batch (``idx`` an (N,) array)."""
        e, ed = joint_errors(obs, self.layout)
        if self.gain_schedule is None:
            kp, kd = self.kp, self.kd
        else:
            self._reserve(int(np.max(idx)) + 1)
            kp, kd = self._kp_env[idx], self._kd_env[idx]
        return self.feedforward(info, idx) + kp * e + kd * ed

    def _reserve(self, n: int) -> None:
        if n > self._kp_env.shape[0]:
            grow = n - self._kp_env.shape[0]
            self._kp_env = np.vstack([self._kp_env, np.tile(self.kp, (grow, 1))])
            self._kd_env = np.vstack([self._kd_env, np.tile(self.kd, (grow, 1))])
