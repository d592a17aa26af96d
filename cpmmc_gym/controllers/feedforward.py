"""Model feedforward along the desired trajectory: T_{-1}(t) of the ILC, the bias of PD, computed torque.

Evaluated on the model the env exposes (the nominal model) at each env's
``info["payload_mass"]`` and desired state ``info["q_desired"]``,
``["qdot_desired"]``, ``["qddot_desired"]``.  A trial repeats the same
desired states, so the result is memoised per env and step k, keyed by the
inputs themselves: a new path, a new load or a new task simply misses the
memo and is computed (one batched model call for all missing envs).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["FEEDFORWARD_KINDS", "Feedforward"]

FEEDFORWARD_KINDS = ("none", "gravity", "inverse_dynamics")


class Feedforward:
    """tau_ff: ``"none"`` (0), ``"gravity"`` (G(q_d)), ``"inverse_dynamics"`` (M q_d_ddot + C q_d_dot + G at q_d).

    ``"inverse_dynamics"`` is the computed-torque feedforward (docs/model.md s. 7).

    Parameters
    ----------
    model : CPMMCModel
        The env's (nominal) model, ``env.unwrapped.model``.
    kind : str
        One of :data:`FEEDFORWARD_KINDS`.
    """

    def __init__(self, model, kind: str = "gravity"):
        if kind not in FEEDFORWARD_KINDS:
            raise ValueError(f"feedforward must be one of {FEEDFORWARD_KINDS}, got {kind!r}")
        self.model = model
        self.kind = kind
        self.dof = int(model.dof)
        d = self.dof
        self._width = 3 * d + 1  # memo key: q_d, qdot_d, qddot_d, m
        self._keys = np.full((0, 0, self._width), np.nan)
        self._vals = np.zeros((0, 0, d))

    def compute(self, q_d, qdot_d, qddot_d, payload_mass=None) -> np.ndarray:
        """Feedforward of one desired state (dof,) or a batch (N, dof); ``payload_mass`` scalar or (N,) [kg]."""
        if self.kind == "none":
            return np.zeros(np.shape(q_d))
        if self.kind == "gravity":
            return self.model.gravity_vector(q_d, payload_mass=payload_mass)
        return self.model.inverse_dynamics(q_d, qdot_d, qddot_d, payload_mass=payload_mass)

    def __call__(self, info: Mapping[str, Any], indices: np.ndarray | None = None) -> np.ndarray:
        """tau_ff at the step of ``info``: (dof,) for a single env's info, (N, dof) for a vector env's."""
        single = np.ndim(info["k"]) == 0
        if self.kind == "none":
            return np.zeros(self.dof) if single else np.zeros((np.shape(info["k"])[0], self.dof))
        k = np.atleast_1d(np.asarray(info["k"], dtype=np.int64))
        n = k.shape[0]
        if indices is None:
            idx = np.arange(n, dtype=np.int64)
        else:
            idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        m = info.get("payload_mass", self.model.payload_mass)
        key = np.empty((n, self._width))
        d = self.dof
        key[:, :d] = np.reshape(info["q_desired"], (n, d))
        key[:, d : 2 * d] = np.reshape(info["qdot_desired"], (n, d))
        key[:, 2 * d : 3 * d] = np.reshape(info["qddot_desired"], (n, d))
        key[:, 3 * d] = np.broadcast_to(np.asarray(m, dtype=np.float64), (n,))
        self._reserve(int(idx.max()) + 1, int(k.max()) + 1)
        hit = np.all(self._keys[idx, k] == key, axis=1)
        if not hit.all():
            miss = np.flatnonzero(~hit)
            km = key[miss]
            tau = self.compute(km[:, :d], km[:, d : 2 * d], km[:, 2 * d : 3 * d], payload_mass=km[:, 3 * d])
            self._keys[idx[miss], k[miss]] = km
            self._vals[idx[miss], k[miss]] = tau
        out = self._vals[idx, k]
        return out[0].copy() if single else out

    def _reserve(self, n_index: int, n_steps: int) -> None:
        """Grow the memo to at least (n_index envs, n_steps steps)."""
        ni, nk = self._keys.shape[:2]
        if n_index <= ni and n_steps <= nk:
            return
        ni2, nk2 = max(ni, n_index), max(nk, n_steps, 2 * nk if n_steps > nk else nk)
        keys = np.full((ni2, nk2, self._width), np.nan)  # NaN never equals a key: an empty slot always misses
        vals = np.zeros((ni2, nk2, self.dof))
        keys[:ni, :nk] = self._keys
        vals[:ni, :nk] = self._vals
        self._keys, self._vals = keys, vals
