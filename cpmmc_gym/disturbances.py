"""Generalized-force disturbances tau_dist(t) (docs/model.md s. 7, eq. 98).

A disturbance is any callable ``d(t: (K,)) -> (K, dof)``.  The env samples it
once per trial on the integrator's grid (:func:`sample_on_grid`), so a
repetitive disturbance costs nothing per step and is the same in every trial.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PaperDisturbance", "NoDisturbance", "SmoothNoise", "sample_on_grid"]


@dataclass(frozen=True)
class PaperDisturbance:
    """The paper's repetitive disturbance (eq. 98), read in this package's coordinate order.

    tau_a(t) = [t1, t1, t1, t2, t2, t2] with t1 = a1 sin(5 t)(1 - e^{-t}) [N m]
    on the slewing joints and t2 = a2 sin(20 t) [N] on the winches.

    Reading: the paper writes diag(t1, t1, t1, t2, t2, t2) with an index order
    that disagrees with its own q; we apply the torque-sized term t1 (200) to
    the slewing motors and the force term t2 (100) to the winches.  The paper
    is silent on the luffing cylinders of the 9-input model; we apply t2 to
    them too (a cylinder is a linear actuator like a winch).

    ``frequency_scale`` f and ``phase`` phi generalise it for task suites
    (docs/model.md s. 12): t1 = a1 sin(5 f t + phi)(1 - e^{-t}),
    t2 = a2 sin(20 f t + phi); f = 1, phi = 0 is eq. 98.
    """

    dof: int = 6
    slewing_amplitude: float = 200.0
    cable_amplitude: float = 100.0
    frequency_scale: float = 1.0
    phase: float = 0.0

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        f, phi = self.frequency_scale, self.phase
        t1 = self.slewing_amplitude * np.sin(5.0 * f * t + phi) * (1.0 - np.exp(-t))
        t2 = self.cable_amplitude * np.sin(20.0 * f * t + phi)
        out = np.empty(t.shape + (self.dof,))
        out[..., 0:3] = t1[..., None]
        out[..., 3:] = t2[..., None]
        return out


@dataclass(frozen=True)
class NoDisturbance:
    """tau_dist = 0."""

    dof: int = 6

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.zeros(t.shape + (self.dof,))


class SmoothNoise:
    """Non-repetitive, seeded disturbance noise: Gaussian knots every ``knot_interval``, linearly interpolated.

    Parameters
    ----------
    std : float or (dof,) array
        Standard deviation at the knots [N m for slewing, N for the others].
    knot_interval : float
        Spacing of the independent knots [s] (a band limit of ~1/(2 interval)).
    """

    def __init__(self, std, dof: int, duration: float, rng: np.random.Generator, knot_interval: float = 0.05):
        std = np.broadcast_to(np.asarray(std, dtype=float), (dof,))
        if not (np.isfinite(std).all() and (std >= 0).all()):
            raise ValueError("disturbance_noise_std must be finite and >= 0")
        if not knot_interval > 0:
            raise ValueError("knot_interval must be > 0 [s]")
        n = int(np.ceil(duration / knot_interval)) + 2
        self._t = np.arange(n) * knot_interval
        self._v = rng.standard_normal((n, dof)) * std

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self._t, self._v[:, j]) for j in range(self._v.shape[1])], axis=-1)


def sample_on_grid(disturbance, n_steps: int, dt: float, n_substeps: int, dof: int) -> np.ndarray:
    """Samples of ``disturbance`` at every RK4 stage time of ``n_steps`` control steps.

    Returns an array ``(n_steps * 2 * n_substeps + 1, dof)``; control step k uses
    rows ``2 n_substeps k`` to ``2 n_substeps (k + 1)`` inclusive.
    """
    rows = n_steps * 2 * n_substeps + 1
    times = np.arange(rows) * (dt / (2 * n_substeps))
    values = np.asarray(disturbance(times), dtype=float)
    if values.shape != (rows, dof):
        raise ValueError(f"disturbance(t) must return shape (len(t), {dof}), got {values.shape}")
    if not np.isfinite(values).all():
        raise ValueError("disturbance(t) returned non-finite values")
    return np.ascontiguousarray(values)
