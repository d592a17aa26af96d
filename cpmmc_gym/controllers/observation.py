"""The fixed, physically scaled observation normalisation of residual policies (no running statistics).

It is the input transform of a trained policy (stored in its ``policy.json``)
and of :class:`cpmmc_gym.wrappers.ScaledObservation`; ``cpmmc_gym.wrappers``
re-exports it.
"""

from __future__ import annotations

import math

import numpy as np

from .base import EnvContext

__all__ = ["ObservationScaler", "OBSERVATION_SCALES"]


#: Typical sizes used by :class:`ObservationScaler` (slewing, cable) for the
#: error slices: about the plant-scaled PD's worst errors on the paper's trial.
OBSERVATION_SCALES = {
    "joint_error": (0.05, 0.25),  # rad, m
    "joint_velocity_error": (0.1, 0.5),  # rad/s, m/s
    "load_position_error": 0.25,  # m
    "load_velocity_error": 0.5,  # m/s
    "cylinder_error": 0.05,  # m (9-input model)
    "cylinder_velocity_error": 0.1,  # m/s
}


class ObservationScaler:
    """Fixed affine normalisation x = clip((obs - offset) / scale, -clip, clip).

    Built from an env's reference (:meth:`from_env`), never from data:

    | slice | offset | scale |
    |---|---|---|
    | ``joint_error`` e | 0 | 0.05 rad (slewing), 0.25 m (cables), 0.05 m (cylinders) |
    | ``joint_velocity_error`` | 0 | 0.1 rad/s, 0.5 m/s, 0.1 m/s |
    | ``q`` | middle of the reference q_d's range | half that range (at least 0.05 rad / 0.5 m) |
    | ``qdot`` | middle of q_d_dot's range | half that range (at least 0.05 rad/s / 0.5 m/s) |
    | ``load_position_error`` | 0 | 0.25 m |
    | ``load_velocity_error`` | 0 | 0.5 m/s |
    | ``phase`` t/T | 0.5 | 0.5 (so it spans [-1, 1]) |

    On a task env (``reference_preview``, whose reference changes per
    trial) ``q`` and ``q_dot`` take fixed workspace-wide ranges instead
    (slewing 0 ± pi rad, cables 12 ± 6 m; rates ± 0.5 rad/s, ± 1.5 m/s),
    the preview offsets ± 0.3 rad / 1.5 m, its rates as q_dot's, its
    accelerations ± 1 rad/s^2 / 3 m/s^2, the joint error integral
    ± 0.02 rad s / 0.1 m s, and the nominal load 6 ± 4 t.

    so that the plant-scaled PD's trial gives entries of order one.  It is
    plain numpy: ``to_dict`` / ``from_dict`` store it as JSON next to a model.

    Parameters
    ----------
    offset, scale : (n_obs,) arrays
    clip : float
        Bound on the normalised entries.
    """

    def __init__(self, offset, scale, clip: float = 10.0):
        self.offset = np.asarray(offset, dtype=np.float64).copy()
        self.scale = np.asarray(scale, dtype=np.float64).copy()
        if self.offset.shape != self.scale.shape or self.offset.ndim != 1:
            raise ValueError("offset and scale must be 1-D arrays of one shape")
        if not (np.isfinite(self.scale).all() and (self.scale > 0).all() and np.isfinite(self.offset).all()):
            raise ValueError("scale must be finite and > 0, offset finite")
        self.clip = float(clip)

    @classmethod
    def from_env(cls, env, clip: float = 10.0) -> "ObservationScaler":
        ctx = EnvContext(env)
        lay = ctx.layout
        ref = ctx.joint_reference
        dof = ctx.dof
        n = lay["phase"].stop
        off = np.zeros(n)
        sc = np.ones(n)
        S = OBSERVATION_SCALES

        def per_joint(pair, cyl):
            return np.array([pair[0]] * 3 + [pair[1]] * 3 + [cyl] * (dof - 6))

        sc[lay["joint_error"]] = per_joint(S["joint_error"], S["cylinder_error"])
        sc[lay["joint_velocity_error"]] = per_joint(S["joint_velocity_error"], S["cylinder_velocity_error"])
        floor_q = per_joint((0.05, 0.5), 0.05)
        floor_qd = per_joint((0.05, 0.5), 0.05)
        for key, arr, floor in (("q", ref.q, floor_q), ("qdot", ref.q_dot, floor_qd)):
            lo, hi = arr.min(axis=0), arr.max(axis=0)
            off[lay[key]] = 0.5 * (lo + hi)
            sc[lay[key]] = np.maximum(0.5 * (hi - lo), floor)
        sc[lay["load_position_error"]] = S["load_position_error"]
        sc[lay["load_velocity_error"]] = S["load_velocity_error"]
        off[lay["phase"]] = 0.5
        sc[lay["phase"]] = 0.5
        if "nominal_payload_mass" in lay:  # a task env: the preview and the load (docs/model.md s. 12.6)
            n = lay["nominal_payload_mass"].stop
            off = np.concatenate([off, np.zeros(n - off.size)])
            sc = np.concatenate([sc, np.ones(n - sc.size)])
            # q and q_dot: the reference changes with the task, so fixed workspace-wide ranges replace its own
            off[lay["q"]] = per_joint((0.0, 12.0), 4.0)
            sc[lay["q"]] = per_joint((math.pi, 6.0), 1.0)
            off[lay["qdot"]] = 0.0
            sc[lay["qdot"]] = per_joint((0.5, 1.5), 0.2)
            for key, sl in lay.items():
                if key.startswith("preview_q_"):
                    sc[sl] = per_joint((0.3, 1.5), 0.2)
                elif key.startswith("preview_qdot_"):
                    sc[sl] = per_joint((0.5, 1.5), 0.2)
                elif key.startswith("preview_qddot_"):
                    sc[sl] = per_joint((1.0, 3.0), 0.5)
            sc[lay["joint_error_integral"]] = per_joint((0.02, 0.1), 0.02)  # [rad s, m s]: 0.1 m for 1 s
            off[lay["nominal_payload_mass"]] = 6.0  # [t]: the training distribution's 2-10 t to [-1, 1]
            sc[lay["nominal_payload_mass"]] = 4.0
        return cls(off, sc, clip)

    def __call__(self, obs) -> np.ndarray:
        x = (np.asarray(obs, dtype=np.float64) - self.offset) / self.scale
        return np.clip(x, -self.clip, self.clip).astype(np.float32)

    def to_dict(self) -> dict:
        return {"offset": self.offset.tolist(), "scale": self.scale.tolist(), "clip": self.clip}

    @classmethod
    def from_dict(cls, d: dict) -> "ObservationScaler":
        return cls(d["offset"], d["scale"], d.get("clip", 10.0))
