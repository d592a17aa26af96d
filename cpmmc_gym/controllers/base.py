"""The controller protocol, for one env or a batch of N envs (PD, robust ILC, residual policies, yours).

A controller sees only what the env gives it: the observation, ``info`` and
the model the env exposes (``env.unwrapped.model``, the nominal model).  It
never reads the simulator's private state.

One protocol serves the single env and the vector env.  Every call names the
env it is about by ``index`` (0 for a single env), so a controller keeps one
state per env (an ILC keeps one memory per env):

* ``begin_trial(trial, info, index)`` after the env's reset, with the reset's
  ``info`` (``trial``, ``payload_mass``, the desired state at k = 0, ...);
* ``act(obs, info, index)`` -> tau (dof,) at every control step;
* ``act_batch(obs, info, indices)`` -> tau (N, dof) for N envs at once, with
  the vector env's ``info`` of per-env arrays (same keys as the single env);
* ``end_trial(trial_log, index)`` when the episode is over.

A controller implements :meth:`Controller.act` or :meth:`Controller.act_batch`
(or both, when a vectorised form is faster); each default is written in terms
of the other.  The runners (:mod:`cpmmc_gym.runner`), the residual wrappers
and the training adapter drive every controller through these four calls.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["Controller", "EnvContext", "gain_vector", "joint_errors", "check_layout", "env_info", "info_rows", "batch_info"]


def env_info(info: Mapping[str, Any], i: int) -> dict:
    """The single-env ``info`` of env ``i`` taken from a vector env's ``info`` of per-env arrays.

    Gymnasium's ``_key`` masks are dropped; entries whose mask is False for
    env ``i`` are left out, as a single env would not have reported them.
    """
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key)
        if mask is not None and not bool(mask[i]):
            continue
        # Gymnasium's sync/async vector envs stack a dict entry (``task``, ``trial_metrics``) key by key
        out[key] = env_info(value, i) if isinstance(value, Mapping) else value[i]
    return out


def info_rows(info: Mapping[str, Any], idx) -> dict:
    """The vector env's ``info`` of the envs ``idx`` only: every per-env entry indexed by ``idx``.

    Entries that Gymnasium's sync/async vector envs stack key by key (a dict of per-env arrays) are
    indexed key by key, so the result is again a vector env's ``info``, of ``len(idx)`` envs.
    """
    return {key: info_rows(value, idx) if isinstance(value, Mapping) else value[idx] for key, value in info.items()}


def batch_info(info: Mapping[str, Any]) -> dict:
    """A single env's ``info`` as the ``info`` of a batch of one (every entry gets a leading axis of 1)."""
    out = {}
    for key, value in info.items():
        if isinstance(value, np.ndarray):
            out[key] = value[None]
        else:
            arr = np.empty(1, dtype=object) if isinstance(value, (dict, str, type(None))) else None
            if arr is None:
                out[key] = np.asarray([value])
            else:
                arr[0] = value
                out[key] = arr
    return out


class Controller:
    """A trial-by-trial controller of one env or of N envs side by side.

    Subclasses implement :meth:`act` or :meth:`act_batch`; :meth:`begin_trial`
    and :meth:`end_trial` are optional (a learning controller overrides them).

    ``index`` is the env's index in a vector env (0 for a single env).
    ``info`` of :meth:`begin_trial` is the reset's ``info``: ``trial``,
    ``payload_mass``, ``q``, ``qdot``, ``q_desired``, ``qdot_desired``,
    ``qddot_desired`` and ``k`` = 0 (keys of :class:`cpmmc_gym.envs.CPMMCEnv`).
    A controller that needs a model evaluates the nominal model
    (``env.unwrapped.model``) at the env's ``info["payload_mass"]``: the
    model's methods take a ``payload_mass`` argument, scalar or per state.

    Attributes
    ----------
    dof : int
        Number of generalized forces the controller returns.
    """

    #: number of generalized forces the controller returns
    dof: int

    def begin_trial(self, trial: int, info: Mapping[str, Any] | None = None, index: int = 0) -> None:
        """Called after the env's reset, with the trial index ``info["trial"]`` and the reset's ``info``."""

    def act(self, obs: np.ndarray, info: Mapping[str, Any], index: int = 0) -> np.ndarray:
        """Generalized forces tau, shape (dof,) [N m, N], for env ``index``.

        The default calls :meth:`act_batch` on a batch of one.
        """
        if type(self).act_batch is Controller.act_batch:
            raise NotImplementedError(f"{type(self).__name__} must implement act() or act_batch()")
        return self.act_batch(np.asarray(obs)[None], batch_info(info), np.array([index]))[0]

    def act_batch(self, obs: np.ndarray, info: Mapping[str, Any], indices: np.ndarray | None = None) -> np.ndarray:
        """Generalized forces of N envs, shape (N, dof).

        Parameters
        ----------
        obs : (N, n_obs) array
            The envs' observations.
        info : dict of (N, ...) arrays
            The vector env's ``info`` (per-env arrays under the single env's keys).
        indices : (N,) int array, optional
            The envs' indices (default 0..N-1): row r of ``obs`` is env ``indices[r]``.

        The default calls :meth:`act` once per env.
        """
        if type(self).act is Controller.act:
            raise NotImplementedError(f"{type(self).__name__} must implement act() or act_batch()")
        obs = np.asarray(obs)
        idx = np.arange(obs.shape[0]) if indices is None else np.asarray(indices)
        return np.stack([np.asarray(self.act(obs[r], env_info(info, r), int(idx[r])), dtype=np.float64)
                         for r in range(obs.shape[0])])

    def end_trial(self, trial_log: Mapping[str, Any] | None, index: int = 0) -> None:
        """Called once the episode is over, with the env's trial log (``info["trial_log"]``)."""


def joint_errors(obs: np.ndarray, layout: dict) -> tuple[np.ndarray, np.ndarray]:
    """(e, e_dot) = (q_d - q, q_d_dot - q_dot) read from an observation (dof + ...) or a batch (N, ...) by name."""
    obs = np.asarray(obs, dtype=np.float64)
    return obs[..., layout["joint_error"]], obs[..., layout["joint_velocity_error"]]


def gain_vector(name: str, value, dof: int, allow_zero: bool = True) -> np.ndarray:
    """A scalar or (dof,) gain as a validated (dof,) float array (finite, >= 0 or > 0)."""
    try:
        v = np.broadcast_to(np.asarray(value, dtype=float), (dof,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a scalar or an array of shape ({dof},), got {value!r}") from None
    ok = np.isfinite(v).all() and ((v >= 0).all() if allow_zero else (v > 0).all())
    if not ok:
        raise ValueError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {v.tolist()}")
    return v


def check_layout(layout: dict) -> dict:
    """The env's ``observation_structure``, checked for the fields controllers read."""
    for key in ("joint_error", "joint_velocity_error"):
        if not isinstance(layout, dict) or key not in layout:
            raise ValueError(f"layout must be the env's observation_structure with {key!r}")
    return layout


class EnvContext:
    """What a controller may know of an env before it runs: the nominal model, the observation layout,
    the reference's start q_d(0) and the action limits.

    Works for a single env (``CPMMCEnv``, wrapped or not), the native
    ``CPMMCVectorEnv`` and Gymnasium's ``SyncVectorEnv`` of single envs.

    Attributes
    ----------
    model : CPMMCModel
        ``env.unwrapped.model``: the model controllers see.
    layout : dict
        ``observation_structure``.
    joint_reference : JointReference
        The env's reference on the control grid (q_d, q_d_dot, q_d_ddot, P_d).
    initial_q : (dof,) array
        q_d(0) of the env's reference (the pose plant-scaled gains are taken at).
    action_limit : (dof,) array
        The env's actuator limits [N m, N].
    num_envs : int
        1 for a single env.
    """

    def __init__(self, env):
        u = env.unwrapped
        if not hasattr(u, "model") and hasattr(u, "envs"):  # gymnasium SyncVectorEnv
            u = u.envs[0].unwrapped
            self.num_envs = len(env.unwrapped.envs)
        else:
            self.num_envs = int(getattr(u, "num_envs", 1))
        if not hasattr(u, "model"):
            raise TypeError(f"controllers need a CPMMC env (single or vector), got {type(env).__name__}")
        self.model = u.model
        self.dof = int(u.model.dof)
        self.layout = u.observation_structure
        self.joint_reference = u.joint_reference
        self.initial_q = np.asarray(u.joint_reference.q[0], dtype=np.float64)
        space = getattr(u, "single_action_space", None)
        if space is None:
            space = u.action_space
        self.action_limit = np.asarray(space.high, dtype=np.float64).reshape(-1)[: self.dof]
