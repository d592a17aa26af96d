"""Robust iterative learning control, the paper's law (Qian, Zi & Ding 2015, eqs. 82-84; MODEL.md s. 7).

Trial j = 0, 1, ...::

    T_j(t) = beta(j) (K_p0 e_j(t) + K_d0 e_dot_j(t)) + T_{j-1}(t) + E sgn(y_{j-1}(t))
    e = q_d - q,   y = e_dot + Lambda e,   beta(j+1) > beta(j) >= 1,   E >= 0

The memory is indexed by the control step k (``info["k"]``): ``T_{j-1}[k]``
and ``sgn(y_{j-1}[k])``.  Trial 0 uses T_{-1} = a model feedforward along
q_d and sgn(y_{-1}) = 0, so with beta(0) = 1 it is exactly the PD baseline
(:class:`cpmmc_gym.controllers.PDController`) with the same feedforward.
"""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path
from typing import Callable

import numpy as np

from .base import Controller, check_layout, gain_vector, joint_errors
from .feedforward import FEEDFORWARD_KINDS, Feedforward
from .pd import paper_gains, plant_scaled_gains

__all__ = ["RobustILC", "linear_beta", "default_robust_gain"]

#: File format version of :meth:`RobustILC.save`.
_FORMAT_VERSION = 1


def linear_beta(slope: float = 0.2) -> Callable[[int], float]:
    """beta(j) = 1 + slope j, the default gain schedule (slope 0.2, MODEL.md s. 7).

    The paper only requires beta(j+1) > beta(j) >= 1 and gives no values;
    a linear growth of 20 % per trial doubles the feedback gains by trial 5,
    which keeps the growing loop well inside the step-size limit of the
    RK4 integrator for the plant-scaled gains.
    """
    if not (isinstance(slope, numbers.Real) and math.isfinite(slope) and slope > 0):
        raise ValueError(f"beta slope must be a finite number > 0, got {slope!r}")
    slope = float(slope)

    def beta(j: int) -> float:
        return 1.0 + slope * j

    beta.slope = slope  # lets save() store the schedule
    return beta


def default_robust_gain(dof: int) -> np.ndarray:
    """E = 20 N m (slewing), 10 N (winches), 10 N (cylinders): a tenth of the eq. 98 disturbance amplitudes.

    Choice: the paper (eq. 100) sizes E by the trial-to-trial change of the
    lumped disturbance d_1 (disturbance plus linearisation remainder), which
    it does not quantify.  The eq. 98 disturbance is repetitive, so the change
    is the remainder only; a tenth of the disturbance amplitudes (200 N m,
    100 N) is a bounded correction per trial that stays far below the
    feedback terms, so the sign term cannot chatter the actuators.
    """
    return np.array([20.0] * 3 + [10.0] * 3 + [10.0] * (dof - 6))


def _check_beta(beta: Callable[[int], float], n: int = 50) -> None:
    """beta(j+1) > beta(j) >= 1, checked on j = 0..n (the paper's condition on the gain factor)."""
    try:
        values = [float(beta(j)) for j in range(n + 1)]
    except Exception as exc:  # noqa: BLE001 - re-raised with the argument's name
        raise ValueError(f"beta must be a callable beta(j: int) -> float; calling it failed: {exc}") from exc
    if not all(math.isfinite(b) for b in values):
        raise ValueError(f"beta(j) must be finite, got {values[:5]}...")
    if values[0] < 1.0:
        raise ValueError(f"beta(0) must be >= 1, got {values[0]}")
    for j in range(n):
        if not values[j + 1] > values[j]:
            raise ValueError(f"beta must increase strictly: beta({j + 1}) = {values[j + 1]} <= beta({j}) = {values[j]}")


class RobustILC(Controller):
    """The paper's robust ILC (eqs. 82-84) with trial memory indexed by the control step k.

    Parameters
    ----------
    model : CPMMCModel
        The env's model (``env.unwrapped.model``), for T_{-1} only.
    kp0, kd0 : scalar or (dof,) arrays
        Initial diagonal gains K_p0, K_d0 [N m/rad, N/m; N m s/rad, N s/m].
    layout : dict
        The env's ``observation_structure`` (e and e_dot are read by name).
    beta : callable or float, optional
        Gain factor beta(j); a float s means beta(j) = 1 + s j.  Default
        :func:`linear_beta` (1 + 0.2 j).  Must satisfy beta(j+1) > beta(j) >= 1
        (checked for j = 0..50; ``ValueError`` otherwise).
    robust_gain : scalar or (dof,), optional
        E >= 0 [N m, N].  Default :func:`default_robust_gain`.
    lam : scalar or (dof,)
        Lambda > 0 of y = e_dot + Lambda e [1/s].  Default 1 (the paper's
        y = e_dot + e, eq. 84).
    feedforward : {"none", "gravity", "inverse_dynamics"}
        T_{-1}(t), the torque "of trial -1": a model term along q_d
        (:class:`~cpmmc_gym.controllers.feedforward.Feedforward`).  Default
        ``"gravity"``, G(q_d): the reading of MODEL.md s. 7 that makes the PD
        baseline the ILC's first trial and leaves all dynamics to be learned.
    action_limit : scalar or (dof,), optional
        Actuator limits [N m, N] (``env.action_space.high``).  The command is
        clipped to them and the *clipped* command is what the memory stores:
        the memory then holds the torque the plant really received, so a
        saturated actuator cannot wind the memory up trial after trial.
        None: no clipping.
    frozen : bool
        Replay the memory without learning: ``begin_trial`` neither resets
        nor checks the trial index, ``end_trial`` does not update the memory,
        and beta is held at beta(``trial``) (e.g. a fixed ILC base under a
        residual policy).

    Notes
    -----
    *Memory.*  ``act`` records, per step k, its own (clipped) command T_j[k]
    and sgn(y_j[k]); ``end_trial`` makes them the memory of trial j.  The
    command is recorded by the ILC itself, not read from the env's
    ``trial_log["tau"]``, so it stays the ILC's own term when a residual
    policy is added on top.  A trial that ends early (termination at step n)
    updates the memory only for k < n; beyond n the older memory is kept (or
    T_{-1} and sgn = 0 if no trial reached that far yet).  The trial still
    counts: the next trial is j + 1.

    *Start of a trial.*  With the same initial state in every trial,
    e_j(0) = e_dot_j(0) = y_j(0) = 0, so T_j(0) = T_{-1}(0) for every j: the
    law cannot learn the torque of the first step.  With gravity feedforward
    T_{-1} misses the start-up inertial force of a reference that starts in
    motion; the learnt correction of the first ~0.2 s then overshoots on the
    cable whose ideal tension starts lowest, and can briefly slacken it.
    Giving step 0 the exact inverse dynamics barely changes that slack, so
    it is the learning transient, not step 0 itself (results/paper/report.md).

    *Trial index.*  ``begin_trial(j)`` receives the env's ``info["trial"]``:
    j = 0 starts a new experiment (memory cleared to T_{-1}); j equal to
    :attr:`trial` continues; any other j raises ``ValueError``, because the
    memory would belong to another trial (restart a loaded controller's env
    with ``reset(options={"trial": ilc.trial})``).
    """

    def __init__(
        self,
        model,
        kp0,
        kd0,
        layout: dict,
        beta: Callable[[int], float] | float | None = None,
        robust_gain=None,
        lam=1.0,
        feedforward: str = "gravity",
        action_limit=None,
        frozen: bool = False,
    ):
        self.model = model
        self.dof = int(model.dof)
        d = self.dof
        self.kp0 = gain_vector("kp0", kp0, d)
        self.kd0 = gain_vector("kd0", kd0, d)
        self.robust_gain = gain_vector("robust_gain", default_robust_gain(d) if robust_gain is None else robust_gain, d)
        self.lam = gain_vector("lam", lam, d, allow_zero=False)
        if beta is None:
            beta = linear_beta()
        elif isinstance(beta, numbers.Real) and not isinstance(beta, bool):
            beta = linear_beta(beta)
        elif not callable(beta):
            raise ValueError(f"beta must be a callable beta(j) or a slope (float), got {beta!r}")
        _check_beta(beta)
        self.beta = beta
        if feedforward not in FEEDFORWARD_KINDS:
            raise ValueError(f"feedforward must be one of {FEEDFORWARD_KINDS}, got {feedforward!r}")
        self.feedforward = Feedforward(model, feedforward)
        self.action_limit = None if action_limit is None else gain_vector("action_limit", action_limit, d, allow_zero=False)
        self.layout = check_layout(layout)
        self._e = layout["joint_error"]
        self._ed = layout["joint_velocity_error"]
        self.frozen = bool(frozen)
        #: index of the next trial to run (= number of trials in the memory)
        self.trial = 0
        self._current: int | None = None  # trial in progress
        self._alloc(0)
        self._set_gains(0)

    # ---------------------------------------------------------- constructors
    @classmethod
    def from_paper(cls, model, layout: dict, **kw) -> "RobustILC":
        """Eq. 99 gains exactly: K_p0 = 2 K_d0 = diag(3000, 3000, 3000, 1500, 1500, 1500).

        For the 9-input model the cylinders get the cable gains (1500, 750),
        the choice of :func:`~cpmmc_gym.controllers.pd.paper_gains`.  Other
        keywords go to the constructor.
        """
        kp, kd = paper_gains(model.dof)
        return cls(model, kp, kd, layout, **kw)

    @classmethod
    def from_env(
        cls,
        env,
        gains: str = "plant",
        omega: float = 2.0,
        zeta: float = 1.0,
        gain_payload_mass: float | None = None,
        **kw,
    ) -> "RobustILC":
        """Build from an env: ``gains="paper"`` (eq. 99) or ``"plant"``.

        ``"plant"``: :func:`~cpmmc_gym.controllers.pd.plant_scaled_gains`
        with ``omega`` [rad/s], ``zeta`` and the payload ``gain_payload_mass``
        [kg] the gains are tuned for (default: the env's).  The action limits
        default to the env's (``env.action_space.high``); other keywords go to
        the constructor.
        """
        u = env.unwrapped
        kw.setdefault("action_limit", np.asarray(u.action_space.high, dtype=float))
        if gains == "paper":
            return cls.from_paper(u.model, u.observation_structure, **kw)
        if gains == "plant":
            kp, kd = plant_scaled_gains(
                u.model, omega=omega, zeta=zeta, payload_mass=gain_payload_mass, q0=u.reference.q[0]
            )
            return cls(u.model, kp, kd, u.observation_structure, **kw)
        raise ValueError(f"gains must be 'paper' or 'plant', got {gains!r}")

    # -------------------------------------------------------------- memory
    def _alloc(self, n: int) -> None:
        d = self.dof
        self._T_prev = np.zeros((n, d))
        self._s_prev = np.zeros((n, d))
        self._known = np.zeros(n, dtype=bool)
        self._T_cur = np.zeros((n, d))
        self._s_cur = np.zeros((n, d))
        self._seen = np.zeros(n, dtype=bool)

    def _grow(self, k: int) -> None:
        n = max(2 * len(self._known), k + 1, 64)
        old = (self._T_prev, self._s_prev, self._known, self._T_cur, self._s_cur, self._seen)
        self._alloc(n)
        for new, a in zip((self._T_prev, self._s_prev, self._known, self._T_cur, self._s_cur, self._seen), old):
            new[: len(a)] = a

    def _set_gains(self, j: int) -> None:
        b = float(self.beta(j))
        self._kp = b * self.kp0
        self._kd = b * self.kd0

    def reset_memory(self) -> None:
        """Forget everything learnt: the next trial is trial 0 (T_{-1}, no sign term)."""
        self._known[:] = False
        self._T_prev[:] = 0.0
        self._s_prev[:] = 0.0
        self.trial = 0
        self._current = None

    @property
    def memory_length(self) -> int:
        """Number of leading steps k that hold a learnt T_{j-1}[k] (0 before the first trial ends)."""
        idx = np.flatnonzero(~self._known)
        return int(idx[0]) if idx.size else len(self._known)

    def memory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (T_prev (n, dof) [N m, N], sgn(y_prev) (n, dof), known (n,) bool) over the allocated steps."""
        return self._T_prev.copy(), self._s_prev.copy(), self._known.copy()

    # ------------------------------------------------------------ protocol
    def begin_trial(self, trial: int) -> None:
        if self.frozen:
            self._current = self.trial
            self._set_gains(self.trial)
            return
        j = int(trial)
        if j == 0:
            self.reset_memory()
        elif j != self.trial:
            raise ValueError(
                f"RobustILC: the env starts trial {j} but the memory holds trial {self.trial - 1} "
                f"(the next one is {self.trial}); reset the env with options={{'trial': {self.trial}}} "
                "or with trial 0 to start over"
            )
        self._current = j
        self._seen[:] = False
        self._set_gains(j)

    def act(self, obs, info) -> np.ndarray:
        if self._current is None:
            raise RuntimeError("RobustILC.act called before begin_trial(trial)")
        k = int(info["k"])
        if k >= len(self._known):
            self._grow(k)
        o = np.asarray(obs, dtype=np.float64)
        e = o[self._e]
        ed = o[self._ed]
        T_prev = self._T_prev[k] if self._known[k] else self.feedforward(info)
        # written so that trial 0 (beta = 1, sgn term 0) is bit-identical to PDController
        tau = T_prev + self._kp * e + self._kd * ed + self.robust_gain * self._s_prev[k]
        if self.action_limit is not None:
            tau = np.clip(tau, -self.action_limit, self.action_limit)
        self._T_cur[k] = tau
        self._s_cur[k] = np.sign(ed + self.lam * e)
        self._seen[k] = True
        return tau

    def end_trial(self, trial_log: dict | None = None) -> None:
        """Make the trial's commands and signs the memory, for the steps it executed only."""
        if self._current is None:
            raise RuntimeError("RobustILC.end_trial called without a trial in progress")
        if not self.frozen:
            m = self._seen
            self._T_prev[m] = self._T_cur[m]
            self._s_prev[m] = self._s_cur[m]
            self._known |= m
            self.trial = self._current + 1
        self._current = None

    # ----------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike) -> None:
        """Write memory, trial index, gains, E, Lambda, beta and feedforward kind to a numpy ``.npz``.

        numpy appends ``.npz`` to a ``path`` without it; :meth:`load` accepts either name.

        A callable ``beta`` that is not a :func:`linear_beta` cannot be
        stored: its slope is saved as NaN and :meth:`load` then raises
        ``ValueError`` unless the callable is passed again (``beta=...``).
        """
        slope = getattr(self.beta, "slope", None)
        known = np.flatnonzero(self._known)
        n = int(known[-1]) + 1 if known.size else 0
        np.savez(
            path,
            format_version=_FORMAT_VERSION,
            dof=self.dof,
            trial=self.trial,
            T_prev=self._T_prev[:n],
            sgn_prev=self._s_prev[:n],
            known=self._known[:n],
            kp0=self.kp0,
            kd0=self.kd0,
            robust_gain=self.robust_gain,
            lam=self.lam,
            beta_slope=np.nan if slope is None else float(slope),
            feedforward=self.feedforward.kind,
            action_limit=np.full(self.dof, np.nan) if self.action_limit is None else self.action_limit,
            payload_mass=float(self.model.payload_mass),
        )

    @classmethod
    def load(cls, path: str | os.PathLike, model, layout: dict, beta=None, frozen: bool = False) -> "RobustILC":
        """Rebuild a controller written by :meth:`save`; it continues with trial ``trial``.

        ``model`` and ``layout`` come from the env (``env.unwrapped``);
        ``beta`` is needed only if the saved one was a custom callable.
        """
        path = Path(path)
        if not path.exists() and path.with_name(path.name + ".npz").exists():
            path = path.with_name(path.name + ".npz")
        with np.load(path, allow_pickle=False) as z:
            if int(z["format_version"]) != _FORMAT_VERSION:
                raise ValueError(f"{path}: unknown RobustILC file version {int(z['format_version'])}")
            dof = int(z["dof"])
            if dof != model.dof:
                raise ValueError(f"{path} holds a {dof}-input ILC but the model has {model.dof} inputs")
            slope = float(z["beta_slope"])
            if beta is None:
                if math.isnan(slope):
                    raise ValueError(f"{path} was saved with a custom beta(j): pass it as load(..., beta=...)")
                beta = linear_beta(slope)
            lim = z["action_limit"]
            ilc = cls(
                model, z["kp0"], z["kd0"], layout, beta=beta, robust_gain=z["robust_gain"], lam=z["lam"],
                feedforward=str(z["feedforward"]), action_limit=None if np.isnan(lim).any() else lim, frozen=frozen,
            )
            n = z["known"].shape[0]
            ilc._alloc(n)
            ilc._T_prev[:] = z["T_prev"]
            ilc._s_prev[:] = z["sgn_prev"]
            ilc._known[:] = z["known"]
            ilc.trial = int(z["trial"])
        ilc._set_gains(ilc.trial)
        return ilc
