"""Policy input features: entries a residual policy observes beyond the env's (scaled) observation.

A feature is a function of the reference, the nominal model and the
residual scale only, never of the true plant, so it is the same at training
and at deployment and leaks nothing a controller may not know
(docs/model.md s. 12.6).  The one feature so far:

``"feedforward"``
    What computed torque adds to the PD base, in units of the residual action:

        f = (tau_ID(q_d, qdot_d, qddot_d) - G(q_d)) / scale,

    tau_ID = M qddot_d + C qdot_d + G the nominal model's inverse dynamics and
    G its gravity vector, both at the desired state of the step the policy
    acts on (``info["q_desired"]``, ``["qdot_desired"]``,
    ``["qddot_desired"]``) and at the nominal load ``info["payload_mass"]``;
    ``scale`` the env's unit residual action
    (:meth:`~cpmmc_gym.controllers.residual.ResidualRule.scales`).  Over the
    PD base (gravity feedforward), the action a = f is exactly computed
    torque (the registry's ``ct``).

Why (choice): the plain observation already holds everything f is made of
(the preview's accelerations, the state and the nominal load), but the
inverse dynamics is a product of a configuration-dependent inertia with the
accelerations, which an MLP learns slowly.  Handing it over lets a residual
over PD start from the model-based correction and learn what the model gets
wrong (the load, the boom inertia, friction and lag of the true plant).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["POLICY_FEATURES", "PolicyFeatures"]

#: The names a policy's ``policy_features`` may hold, in the order they are appended.
POLICY_FEATURES = ("feedforward",)


class PolicyFeatures:
    """The features ``names`` of one env or N envs, appended after the scaled observation.

    Parameters
    ----------
    names : sequence of str
        A non-empty subset of :data:`POLICY_FEATURES`, without repeats.
    model : CPMMCModel
        The env's (nominal) model, ``env.unwrapped.model``.
    """

    #: the ``info`` entries the features read
    INFO_KEYS = ("k", "q_desired", "qdot_desired", "qddot_desired", "payload_mass")

    def __init__(self, names: Sequence[str], model):
        names = tuple(names)
        unknown = [n for n in names if n not in POLICY_FEATURES]
        if unknown or not names or len(set(names)) != len(names):
            raise ValueError(f"policy_features must be distinct names of {POLICY_FEATURES}, got {list(names)!r}")
        self.names = names
        self.model = model
        self.dof = int(model.dof)

    @property
    def size(self) -> int:
        """Number of entries appended to the observation."""
        return self.dof * len(self.names)

    def __call__(self, info: Mapping[str, Any], indices, scale: np.ndarray) -> np.ndarray:
        """The features of the step of ``info``: (size,) for a single env's info, (N, size) for a vector env's.

        ``indices``: the env index (single) or the (N,) env indices of the
        rows of ``info`` (the features do not depend on them); ``scale``:
        their unit residual actions, (dof,) or (N, dof).
        """
        single = np.ndim(info["k"]) == 0
        d = self.dof
        q = np.reshape(np.asarray(info["q_desired"], dtype=np.float64), (-1, d))
        qdot = np.reshape(np.asarray(info["qdot_desired"], dtype=np.float64), (-1, d))
        qddot = np.reshape(np.asarray(info["qddot_desired"], dtype=np.float64), (-1, d))
        n = q.shape[0]
        m = np.broadcast_to(np.asarray(info.get("payload_mass", self.model.payload_mass), dtype=np.float64), (n,))
        # one (M, C, G) call for both terms; tau_ID is summed as CPMMCModel.inverse_dynamics sums it, so f is
        # bit for bit (inverse_dynamics - gravity_vector) / scale (G does not depend on q_dot)
        M, C, G = self.model.dynamics_terms(q, qdot, payload_mass=m)
        M, C, G = M.reshape(n, d, d), C.reshape(n, d, d), G.reshape(n, d)
        tau = np.einsum("nij,nj->ni", M, qddot) + np.einsum("nij,nj->ni", C, qdot) + G
        f = (tau - G) / np.reshape(scale, (n, d))
        return f.reshape(self.size) if single else f.reshape(n, self.size)

    def observe(self, scaled_obs, info: Mapping[str, Any], indices, scale: np.ndarray) -> np.ndarray:
        """``scaled_obs`` (n_obs,) or (N, n_obs) with the features appended (float64)."""
        x = np.asarray(scaled_obs, dtype=np.float64)
        f = self(info, indices, scale)
        return np.concatenate([x, f.reshape(x.shape[:-1] + (self.size,))], axis=-1)
