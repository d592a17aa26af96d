"""The task envs' observation: the plain observation, a preview of the reference and the nominal load (s. 12.6).

What a policy needs to track *many* paths (issue 9): the plain observation
(errors, state, phase) says where the load is against the reference now,
but not where the reference goes.  The preview adds, for each horizon h of
``preview_steps`` (control steps), the desired joint motion ahead in the
joint frame, relative to the present desired pose so that it does not depend
on where in the workspace the path lies:

    q_d(k + h) - q_d(k),   q_d_dot(k + h),   q_d_ddot(k + h)

(rows past the trial's end repeat its last row); then the integral of the
observed joint error over the trial so far, sum_k e_k dt (the information
about a constant model error, such as an unknown load, that a memoryless
policy otherwise lacks: with it a policy can act as a PI controller and
adapt within the trial); and the nominal load m [t] the controllers are
told.  Computed in numpy from the env's reference table, one implementation
for the single and the vector env.
"""

from __future__ import annotations

import math

import numpy as np

from . import layouts as lay

__all__ = ["TaskObservation"]

#: bounds of the preview entries: joint offsets as the joint error's, velocities as q_dot's, accelerations
#: 1000 rad/s^2 or m/s^2 (a reference beyond them is clipped, it never ends an episode)
_PREVIEW_BOUNDS = {"preview_q": None, "preview_qdot": 50.0, "preview_qddot": 1000.0}


class TaskObservation:
    """Builds the task observation from the kernel's plain observation and the reference rows ahead.

    Parameters
    ----------
    dof : int
    preview_steps : tuple of int
        Horizons h >= 0 [control steps], strictly increasing.
    plain_low, plain_high : (n_plain,) float32
        Bounds of the plain observation.
    """

    def __init__(self, dof: int, preview_steps, plain_low, plain_high, num_envs: int = 1, dt: float = 0.01):
        steps = tuple(preview_steps)
        if any(isinstance(h, bool) or not isinstance(h, (int, np.integer)) or not 0 <= h <= 1000 for h in steps) \
                or list(steps) != sorted(set(steps)):
            raise ValueError(f"reference_preview must be strictly increasing integers in [0, 1000] "
                             f"[control steps], got {preview_steps!r}")
        self.dof = dof
        self.steps = np.asarray(steps, dtype=np.int64)
        self.layout = lay.task_observation_layout(dof, steps)
        self.n_plain = lay.observation_size(dof)
        self.size = lay.width(self.layout)
        rl = lay.reference_layout(dof)
        self._cols = (rl["q"], rl["qdot"], rl["qddot"])
        low = np.empty(self.size, dtype=np.float32)
        high = np.empty(self.size, dtype=np.float32)
        low[: self.n_plain], high[: self.n_plain] = plain_low, plain_high
        per_joint = np.array([2 * math.pi] * 3 + [100.0] * (dof - 3))
        for h in steps:
            for name in lay.PREVIEW_FIELDS:
                b = per_joint if _PREVIEW_BOUNDS[name] is None else _PREVIEW_BOUNDS[name]
                sl = self.layout[f"{name}_{h}"]
                low[sl], high[sl] = -b, b
        low[self.layout["nominal_payload_mass"]] = 0.0
        high[self.layout["nominal_payload_mass"]] = 20.0
        low[self.layout["joint_error_integral"]] = -per_joint
        high[self.layout["joint_error_integral"]] = per_joint
        self.low, self.high = low, high
        self.dt = float(dt)
        self._error = lay.observation_layout(dof)["joint_error"]
        #: the integral of the observed joint error of each env's trial so far [rad s, m s]
        self.integral = np.zeros((num_envs, dof))

    def reset(self, index) -> None:
        """Start the integral of envs ``index`` anew (a trial starts)."""
        self.integral[index] = 0.0

    def integrate(self, plain: np.ndarray, index=None) -> None:
        """Add e_k dt of the observed plain observation(s) (after the step) to the envs' integrals."""
        e = np.atleast_2d(plain)[:, self._error]
        if index is None:
            self.integral += self.dt * e
        else:
            self.integral[index] += self.dt * e[index]

    def __call__(self, plain: np.ndarray, ref: np.ndarray, ref_index, k, last, nominal_mass) -> np.ndarray:
        """The task observation of one env (``plain`` (n,)) or of N envs (``plain`` (N, n)).

        ``ref`` (R, K+1, w) holds the reference tables, env i reads ``ref[ref_index[i]]``; ``ref_index``,
        ``k``, ``last`` (each env's K) and ``nominal_mass`` are scalars for one env, (N,) arrays for N.
        """
        single = plain.ndim == 1
        P = plain[None] if single else plain
        n = P.shape[0]
        r = np.atleast_1d(np.asarray(ref_index, dtype=np.int64))
        k = np.atleast_1d(np.asarray(k, dtype=np.int64))
        last = np.atleast_1d(np.asarray(last, dtype=np.int64))
        out = np.empty((n, self.size), dtype=np.float32)
        out[:, : self.n_plain] = P
        rows = np.minimum(k[:, None] + self.steps[None, :], last[:, None])  # (n, H)
        now = ref[r, k][:, self._cols[0]]  # (n, dof)
        ahead = ref[r[:, None], rows]  # (n, H, w)
        d = self.dof
        H = self.steps.size
        block = np.empty((n, H, 3, d))
        block[:, :, 0] = ahead[:, :, self._cols[0]] - now[:, None, :]
        block[:, :, 1] = ahead[:, :, self._cols[1]]
        block[:, :, 2] = ahead[:, :, self._cols[2]]
        out[:, self.n_plain : self.n_plain + 3 * d * H] = block.reshape(n, -1)
        out[:, self.layout["joint_error_integral"]] = self.integral[:n]
        out[:, -1] = np.atleast_1d(np.asarray(nominal_mass, dtype=np.float64)) / 1000.0
        np.clip(out, self.low, self.high, out=out)
        return out[0] if single else out
