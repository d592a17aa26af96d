"""Model feedforward along the desired trajectory, T_{-1}(t) of the ILC and PD's bias.

Computed from the model the env exposes and the desired state in ``info``,
cached by the step index k (the reference is the same in every trial).
"""

from __future__ import annotations

import numpy as np

FEEDFORWARD_KINDS = ("none", "gravity", "inverse_dynamics")


class Feedforward:
    """tau_ff(k): ``"none"`` (0), ``"gravity"`` (G(q_d)), ``"inverse_dynamics"`` (M q_d_ddot + C q_d_dot + G at q_d).

    Parameters
    ----------
    model : CPMMCModel
        The env's model (``env.unwrapped.model``).
    kind : str
        One of :data:`FEEDFORWARD_KINDS`.
    """

    def __init__(self, model, kind: str = "gravity"):
        if kind not in FEEDFORWARD_KINDS:
            raise ValueError(f"feedforward must be one of {FEEDFORWARD_KINDS}, got {kind!r}")
        self.model = model
        self.kind = kind
        self._cache: dict[int, np.ndarray] = {}

    def __call__(self, info: dict) -> np.ndarray:
        k = int(info["k"])
        tau = self._cache.get(k)
        if tau is None:
            tau = self.compute(info["q_desired"], info["qdot_desired"], info["qddot_desired"])
            self._cache[k] = tau
        return tau

    def compute(self, q_d, qdot_d, qddot_d) -> np.ndarray:
        """Feedforward for one desired state (or a batch)."""
        if self.kind == "none":
            return np.zeros(np.shape(q_d))
        if self.kind == "gravity":
            return self.model.gravity_vector(q_d)
        return self.model.inverse_dynamics(q_d, qdot_d, qddot_d)
