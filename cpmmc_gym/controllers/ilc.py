"""Robust iterative learning control, the paper's law (Qian, Zi & Ding 2015, eqs. 82-84; docs/model.md s. 7).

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

from .base import Controller, EnvContext, check_layout, gain_vector, joint_errors
from .feedforward import FEEDFORWARD_KINDS, Feedforward
from .pd import GAIN_KINDS, PlantGainSchedule, paper_gains, plant_scaled_gains

__all__ = ["RobustILC", "linear_beta", "default_robust_gain"]

#: File format version of :meth:`RobustILC.save`.
_FORMAT_VERSION = 1

#: Keys every :meth:`RobustILC.save` file holds.
_FILE_KEYS = ("format_version", "dof", "trial", "T_prev", "sgn_prev", "known", "kp0", "kd0", "robust_gain",
              "lam", "beta_slope", "feedforward", "action_limit", "payload_mass")


def linear_beta(slope: float = 0.2) -> Callable[[int], float]:
    """beta(j) = 1 + slope j, the default gain schedule (slope 0.2, docs/model.md s. 7).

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
    """The paper's robust ILC (eqs. 82-84) with trial memory indexed by the control step k, one memory per env.

    Parameters
    ----------
    model : CPMMCModel
        The env's (nominal) model (``env.unwrapped.model``), for T_{-1} and the gain schedule only.
    kp0, kd0 : scalar or (dof,) arrays
        Initial diagonal gains K_p0, K_d0 [N m/rad, N/m; N m s/rad, N s/m].
    layout : dict
        The env's ``observation_structure`` (e and e_dot are read by name).
    beta : callable or float, optional
        Gain factor beta(j); a float s means beta(j) = 1 + s j.  Default
        :func:`linear_beta` (1 + 0.2 j).  Must satisfy beta(j+1) > beta(j) >= 1
        (checked for j = 0..50; ``ValueError`` otherwise).
    robust_gain : scalar or (dof,), optional
        E >= 0 [N m, N], the gain of the robust term E sgn(y_{j-1}) (eq. 82).
        Default :func:`default_robust_gain`: E = diag(20, 20, 20, 10, 10, 10)
        (and 10 N per cylinder), a tenth of the eq. 98 disturbance amplitudes.
    lam : scalar or (dof,)
        Lambda > 0 [1/s] of the sliding variable y = e_dot + Lambda e (eq. 84).
        Default Lambda = I (the paper's y = e_dot + e).
    feedforward : {"none", "gravity", "inverse_dynamics"}
        T_{-1}(t), the torque "of trial -1": a model term along q_d
        (:class:`~cpmmc_gym.controllers.feedforward.Feedforward`).  Default
        ``"gravity"``, G(q_d): the reading of docs/model.md s. 7 that makes the PD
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
        beta is held at beta(``trial``), and every env replays the one memory
        of env 0 (e.g. a fixed ILC base under a residual policy on N envs).
    gain_schedule : callable, optional
        ``f(q0, payload_mass) -> (kp0, kd0)`` called at every ``begin_trial``
        (see :class:`~cpmmc_gym.controllers.pd.PlantGainSchedule`); None: the
        fixed ``kp0``, ``kd0`` for every env.

    Notes
    -----
    *Memory.*  ``act`` records, per env and step k, its own (clipped) command
    T_j[k] and sgn(y_j[k]); ``end_trial`` makes them the memory of trial j.
    The command is recorded by the ILC itself, not read from the env's
    ``trial_log["tau"]``, so it stays the ILC's own term when a residual
    policy is added on top.  A trial that ends early (termination at step n)
    updates the memory only for k < n; beyond n the older memory is kept (or
    T_{-1} and sgn = 0 if no trial reached that far yet): this is what any
    learning controller should do with the steps an early termination did
    not run, since it has no new information about them.  The trial still
    counts: the next trial is j + 1.  ``n_steps`` of the env is the length
    the memory reaches after a full trial (:attr:`memory_length`).

    *Start of a trial.*  With the same initial state in every trial,
    e_j(0) = e_dot_j(0) = y_j(0) = 0, so T_j(0) = T_{-1}(0) for every j: the
    law cannot learn the torque of the first step.  With gravity feedforward
    T_{-1} misses the start-up inertial force of a reference that starts in
    motion; the learnt correction of the first ~0.2 s then overshoots on the
    cable whose ideal tension starts lowest, and can briefly slacken it.
    Giving step 0 the exact inverse dynamics barely changes that slack, so
    it is the learning transient, not step 0 itself (results/paper/report.md).

    *Trial index.*  ``begin_trial(j, info, index)`` receives the env's
    ``info["trial"]``: j = 0 starts a new experiment for that env (its memory
    cleared to T_{-1}); j equal to the env's :meth:`next_trial` continues;
    any other j raises ``ValueError``, because the memory would belong to
    another trial (restart a loaded controller's env with
    ``reset(options={"trial": ilc.trial})``).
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
        gain_schedule=None,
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
        if not isinstance(frozen, (bool, np.bool_)):
            raise ValueError(f"frozen must be a bool, got {frozen!r}")
        if gain_schedule is not None and not callable(gain_schedule):
            raise ValueError(f"gain_schedule must be None or a callable f(q0, payload_mass) -> (kp0, kd0), got {gain_schedule!r}")
        self.gain_schedule = gain_schedule
        self.frozen = bool(frozen)
        #: payload [kg] of a memory loaded from a file (checked against each env's load), None otherwise
        self.memory_payload_mass: float | None = None
        self.allow_payload_mismatch = False
        self._alloc(1, 0)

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
        """Build from an env (single or vector): ``gains="paper"`` (eq. 99) or ``"plant"``.

        ``"plant"``: :func:`~cpmmc_gym.controllers.pd.plant_scaled_gains`
        with ``omega`` [rad/s] and ``zeta``; with ``gain_payload_mass`` None
        they follow each env's load and reference start
        (:class:`~cpmmc_gym.controllers.pd.PlantGainSchedule`), with a mass
        [kg] they are fixed for that load.  The action limits default to the
        env's; other keywords go to the constructor.
        """
        ctx = EnvContext(env)
        kw.setdefault("action_limit", ctx.action_limit)
        if gains == "paper":
            return cls.from_paper(ctx.model, ctx.layout, **kw)
        if gains != "plant":
            raise ValueError(f"gains must be one of {GAIN_KINDS}, got {gains!r}")
        kp, kd = plant_scaled_gains(ctx.model, omega=omega, zeta=zeta, payload_mass=gain_payload_mass, q0=ctx.initial_q)
        if gain_payload_mass is None:
            kw.setdefault("gain_schedule", PlantGainSchedule(ctx.model, omega, zeta))
        return cls(ctx.model, kp, kd, ctx.layout, **kw)

    # -------------------------------------------------------------- memory
    def _alloc(self, n_envs: int, n: int) -> None:
        d = self.dof
        self._T_prev = np.zeros((n_envs, n, d))
        self._s_prev = np.zeros((n_envs, n, d))
        self._known = np.zeros((n_envs, n), dtype=bool)
        self._T_cur = np.zeros((n_envs, n, d))
        self._s_cur = np.zeros((n_envs, n, d))
        self._seen = np.zeros((n_envs, n), dtype=bool)
        self._trial = np.zeros(n_envs, dtype=np.int64)  # next trial of each env
        self._current = np.full(n_envs, -1, dtype=np.int64)  # trial in progress, -1: none
        self._kp0_env = np.tile(self.kp0, (n_envs, 1))
        self._kd0_env = np.tile(self.kd0, (n_envs, 1))
        self._kp = self._kp0_env * float(self.beta(0))
        self._kd = self._kd0_env * float(self.beta(0))
        self._trial_mass = np.full(n_envs, np.nan)

    _PER_ENV = ("_T_prev", "_s_prev", "_known", "_T_cur", "_s_cur", "_seen", "_trial", "_current", "_kp0_env",
                "_kd0_env", "_kp", "_kd", "_trial_mass")

    def _reserve(self, n_envs: int, n_steps: int) -> None:
        """Grow the per-env arrays to at least ``n_envs`` envs and ``n_steps`` steps (new entries: no memory)."""
        e0, n0 = self._known.shape
        if n_envs <= e0 and n_steps <= n0:
            return
        e1 = max(e0, n_envs)
        n1 = max(n0, n_steps, 64, 2 * n0 if n_steps > n0 else 0)
        old = {name: getattr(self, name) for name in self._PER_ENV}
        self._alloc(e1, n1)
        for name, a in old.items():
            new = getattr(self, name)
            if a.ndim >= 2 and name not in ("_kp0_env", "_kd0_env", "_kp", "_kd"):
                new[: a.shape[0], : a.shape[1]] = a
            else:
                new[: a.shape[0]] = a

    def _set_gains(self, index: int, j: int) -> None:
        b = float(self.beta(j))
        self._kp[index] = b * self._kp0_env[index]
        self._kd[index] = b * self._kd0_env[index]

    def reset_memory(self, index: int | None = None) -> None:
        """Forget everything learnt (for env ``index``, or all): the next trial is trial 0 (T_{-1}, no sign term)."""
        sel = slice(None) if index is None else index
        self._known[sel] = False
        self._T_prev[sel] = 0.0
        self._s_prev[sel] = 0.0
        self._trial[sel] = 0
        self._current[sel] = -1

    @property
    def trial(self) -> int:
        """Index of the next trial of env 0 (= number of trials in its memory); see :meth:`next_trial`."""
        return int(self._trial[0])

    @trial.setter
    def trial(self, j: int) -> None:
        self._trial[0] = int(j)

    def next_trial(self, index: int = 0) -> int:
        """Index of the next trial env ``index`` runs (= number of trials in its memory)."""
        self._reserve(index + 1, 0)
        return int(self._trial[index])

    def memory_length(self, index: int = 0) -> int:
        """Number of leading steps k of env ``index`` that hold a learnt T_{j-1}[k] (0 before its first trial ends)."""
        self._reserve(index + 1, 0)
        idx = np.flatnonzero(~self._known[index])
        return int(idx[0]) if idx.size else int(self._known.shape[1])

    def memory(self, index: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (T_prev (n, dof) [N m, N], sgn(y_prev) (n, dof), known (n,) bool) of env ``index``."""
        self._reserve(index + 1, 0)
        return self._T_prev[index].copy(), self._s_prev[index].copy(), self._known[index].copy()

    # ------------------------------------------------------------ protocol
    def begin_trial(self, trial: int, info=None, index: int = 0) -> None:
        self._reserve(index + 1, 0)
        if info is not None:
            m = float(info.get("payload_mass", self.model.payload_mass))
            self._check_memory_mass(m)
            self._trial_mass[index] = m
            if self.gain_schedule is not None:
                self._kp0_env[index], self._kd0_env[index] = self.gain_schedule(info["q_desired"], m)
        if self.frozen:
            self._current[index] = self._trial[0]
            self._set_gains(index, int(self._trial[0]))
            return
        j = int(trial)
        if j == 0:
            self.reset_memory(index)
        elif j != self._trial[index]:
            raise ValueError(
                f"RobustILC: env {index} starts trial {j} but its memory holds trial {self._trial[index] - 1} "
                f"(the next one is {self._trial[index]}); reset the env with options={{'trial': {self._trial[index]}}} "
                "or with trial 0 to start over"
            )
        self._current[index] = j
        self._seen[index] = False
        self._set_gains(index, j)

    def act(self, obs, info, index: int = 0) -> np.ndarray:
        return self._command(np.asarray(obs)[None], info, np.array([index]), single=True)[0]

    def act_batch(self, obs, info, indices=None) -> np.ndarray:
        obs = np.asarray(obs)
        idx = np.arange(obs.shape[0]) if indices is None else np.asarray(indices, dtype=np.int64)
        return self._command(obs, info, idx, single=False)

    def _command(self, obs, info, idx, single: bool) -> np.ndarray:
        """Eq. 82 for the envs ``idx`` at their steps ``info["k"]``."""
        k = np.atleast_1d(np.asarray(info["k"], dtype=np.int64))
        self._reserve(int(idx.max()) + 1, int(k.max()) + 1)
        if (self._current[idx] < 0).any():
            raise RuntimeError(f"RobustILC.act called before begin_trial for env(s) {idx[self._current[idx] < 0].tolist()}")
        mem = np.zeros_like(idx) if self.frozen else idx  # a frozen ILC replays env 0's memory everywhere
        e, ed = joint_errors(obs, self.layout)
        known = self._known[mem, k]
        T_prev = self._T_prev[mem, k]
        if not known.all():
            ff = self.feedforward(info, idx[0] if single else idx)
            T_prev = np.where(known[:, None], T_prev, ff)
        # written so that trial 0 (beta = 1, sgn term 0) is bit-identical to PDController
        tau = T_prev + self._kp[idx] * e + self._kd[idx] * ed + self.robust_gain * self._s_prev[mem, k]
        if self.action_limit is not None:
            tau = np.clip(tau, -self.action_limit, self.action_limit)
        if not self.frozen:
            self._T_cur[idx, k] = tau
            self._s_cur[idx, k] = np.sign(ed + self.lam * e)
            self._seen[idx, k] = True
        return tau

    def end_trial(self, trial_log=None, index: int = 0) -> None:
        """Make env ``index``'s trial commands and signs its memory, for the steps it executed only."""
        self._reserve(index + 1, 0)
        if self._current[index] < 0:
            raise RuntimeError(f"RobustILC.end_trial called without a trial in progress for env {index}")
        if not self.frozen:
            m = self._seen[index]
            self._T_prev[index, m] = self._T_cur[index, m]
            self._s_prev[index, m] = self._s_cur[index, m]
            self._known[index] |= m
            self._trial[index] = self._current[index] + 1
        self._current[index] = -1

    def _check_memory_mass(self, payload_mass: float) -> None:
        ref = self.memory_payload_mass
        if ref is None or self.allow_payload_mismatch or math.isclose(ref, payload_mass, rel_tol=1e-9):
            return
        raise ValueError(
            f"RobustILC: the loaded memory was learnt with payload_mass={ref} kg but the env's load is "
            f"{payload_mass} kg; load it with allow_payload_mismatch=True to replay it on another load"
        )

    # ----------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike, index: int = 0) -> None:
        """Write env ``index``'s memory, trial index, gains, E, Lambda, beta, feedforward kind and load to a ``.npz``.

        numpy appends ``.npz`` to a ``path`` without it; :meth:`load` accepts either name.

        A callable ``beta`` that is not a :func:`linear_beta` cannot be
        stored: its slope is saved as NaN and :meth:`load` then raises
        ``ValueError`` unless the callable is passed again (``beta=...``).
        """
        self._reserve(index + 1, 0)
        slope = getattr(self.beta, "slope", None)
        known = np.flatnonzero(self._known[index])
        n = int(known[-1]) + 1 if known.size else 0
        mass = self._trial_mass[index]
        np.savez(
            path,
            format_version=_FORMAT_VERSION,
            dof=self.dof,
            trial=int(self._trial[index]),
            T_prev=self._T_prev[index, :n],
            sgn_prev=self._s_prev[index, :n],
            known=self._known[index, :n],
            kp0=self._kp0_env[index],
            kd0=self._kd0_env[index],
            robust_gain=self.robust_gain,
            lam=self.lam,
            beta_slope=np.nan if slope is None else float(slope),
            feedforward=self.feedforward.kind,
            action_limit=np.full(self.dof, np.nan) if self.action_limit is None else self.action_limit,
            payload_mass=float(self.model.payload_mass if math.isnan(mass) else mass),
        )

    @classmethod
    def load(cls, path: str | os.PathLike, model, layout: dict, beta=None, frozen: bool = False,
             allow_payload_mismatch: bool = False) -> "RobustILC":
        """Rebuild a controller written by :meth:`save`; env 0 continues with trial ``trial``.

        ``model`` and ``layout`` come from the env (``env.unwrapped``);
        ``beta`` is needed only if the saved one was a custom callable.  The
        file records the load the memory was learnt with: an env of another
        load (``model.payload_mass`` here, ``info["payload_mass"]`` at each
        ``begin_trial``) raises ``ValueError`` unless
        ``allow_payload_mismatch=True``.  A file that is not a RobustILC
        memory, is corrupt or holds non-finite numbers raises ``ValueError``
        naming the path.
        """
        path = Path(path)
        if not path.exists() and path.with_name(path.name + ".npz").exists():
            path = path.with_name(path.name + ".npz")
        z = _read_memory_file(path)
        dof = int(z["dof"])
        if dof != model.dof:
            raise ValueError(f"{path} holds a {dof}-input ILC but the model has {model.dof} inputs")
        slope = float(z["beta_slope"])
        if beta is None:
            if math.isnan(slope):
                raise ValueError(f"{path} was saved with a custom beta(j): pass it as load(..., beta=...)")
            beta = linear_beta(slope)
        lim = z["action_limit"]
        try:
            ilc = cls(
                model, z["kp0"], z["kd0"], layout, beta=beta, robust_gain=z["robust_gain"], lam=z["lam"],
                feedforward=str(z["feedforward"]), action_limit=None if np.isnan(lim).any() else lim, frozen=frozen,
            )
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        ilc.memory_payload_mass = float(z["payload_mass"])
        ilc.allow_payload_mismatch = bool(allow_payload_mismatch)
        ilc._check_memory_mass(float(model.payload_mass))
        n = z["known"].shape[0]
        ilc._reserve(1, n)
        ilc._T_prev[0, :n] = z["T_prev"]
        ilc._s_prev[0, :n] = z["sgn_prev"]
        ilc._known[0, :n] = z["known"]
        ilc._trial[0] = int(z["trial"])
        ilc._trial_mass[0] = ilc.memory_payload_mass
        ilc._set_gains(0, ilc.trial)
        return ilc


def _read_memory_file(path: Path) -> dict:
    """The arrays of a :meth:`RobustILC.save` file, checked (``ValueError`` naming ``path`` otherwise)."""
    if not path.is_file():
        raise FileNotFoundError(f"no RobustILC memory file at {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            files = set(getattr(z, "files", ()))
            data = {key: z[key] for key in _FILE_KEYS if key in files}
    except Exception as exc:  # noqa: BLE001 - zip, pickle, EOF and format errors of a corrupt or foreign file
        raise ValueError(f"{path} is not a readable RobustILC memory file ({type(exc).__name__}: {exc})") from None
    missing = [key for key in _FILE_KEYS if key not in data]
    if missing:
        raise ValueError(f"{path} is not a RobustILC memory file (missing {missing})")
    if int(data["format_version"]) != _FORMAT_VERSION:
        raise ValueError(f"{path}: unknown RobustILC file version {int(data['format_version'])}")
    n, d = int(data["known"].shape[0]), int(data["dof"])
    if data["T_prev"].shape != (n, d) or data["sgn_prev"].shape != (n, d):
        raise ValueError(f"{path}: memory arrays of shapes {data['T_prev'].shape}, {data['sgn_prev'].shape}, expected ({n}, {d})")
    for key in ("T_prev", "sgn_prev", "kp0", "kd0", "robust_gain", "lam"):
        if not np.isfinite(data[key]).all():
            raise ValueError(f"{path}: {key} holds non-finite values")
    m = float(data["payload_mass"])
    if not (math.isfinite(m) and m > 0):
        raise ValueError(f"{path}: payload_mass must be finite and > 0 kg, got {m}")
    return data
