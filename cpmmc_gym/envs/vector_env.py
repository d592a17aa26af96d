"""The native batched CPMMC env: one threaded kernel call per step for all N envs."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import transition as tr
from .trial import TrialSetup, requested_trial


class CPMMCVectorEnv(VectorEnv):
    """N copies of ``CPMMC-v0`` stepped by one batched kernel (:func:`transition_batch`).

    Same numbers as N single :class:`CPMMCEnv` side by side (tested), with
    Gymnasium's ``NEXT_STEP`` autoreset: the step after an env ends resets it
    (its action is ignored, reward 0, terminated/truncated False).

    Arguments are those of :class:`CPMMCEnv` (except ``render_mode`` and
    ``record_log``: the vector env keeps no trial log) plus:

    | Parameter | Default | Description |
    |---|---|---|
    | `num_envs` | 1 | N |
    | `payload_mass_range` | None | `(low, high)` [kg]: each env draws its load uniformly from `self.np_random` at every reset (domain randomisation); None: every env uses `payload_mass` |
    | `payload_masses` | None | fixed per-env masses, shape (N,) [kg] (exclusive with the range) |

    ``infos`` holds per-env arrays (each with its Gymnasium ``_key`` mask):
    ``trial``, ``t``, ``k``, ``payload_mass``, ``load_error``,
    ``cable_tensions``, ``lateral_forces``, ``reward_tracking``,
    ``reward_effort``, ``reward_lateral``, ``cost``, ``action_clipped``,
    ``episode_max_load_error`` (running max over the episode) and
    ``termination_reason`` (object array, None while running).  On the step
    that resets an env its entries describe the new trial's initial state
    (k = 0, no forces: tensions, lateral forces and rewards are 0).

    Randomness (payload masses drawn from ``payload_mass_range``, the
    non-repetitive disturbance noise, the observation noise) comes from the
    vector env's ``np_random``, so a seeded vector env is reproducible, but its
    noise is not that of N separately seeded single envs.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        payload_mass_range: tuple[float, float] | None = None,
        payload_masses=None,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        if not (isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("CPMMCVectorEnv does not render; use CPMMCEnv(render_mode=...)")
        kwargs.pop("record_log", None)
        self.setup = TrialSetup(**kwargs)
        s = self.setup
        self.num_envs = int(num_envs)
        self.model = s.model
        self.reference = s.joint_reference
        self.dof = self.model.dof
        self.dt = s.dt
        self.n_steps = s.n_steps
        self.single_action_space = spaces.Box(
            -s.action_limit.astype(np.float32), s.action_limit.astype(np.float32), dtype=np.float32
        )
        self.single_observation_space = spaces.Box(s.obs_low_f32, s.obs_high_f32, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.observation_structure = dict(s.layout)
        if payload_mass_range is not None and payload_masses is not None:
            raise ValueError("give payload_mass_range or payload_masses, not both")
        if payload_mass_range is not None:
            try:
                lo, hi = (float(x) for x in payload_mass_range)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"payload_mass_range must be (low, high) [kg], got {payload_mass_range!r}") from exc
            if not (np.isfinite([lo, hi]).all() and 0 < lo <= hi):
                raise ValueError(f"payload_mass_range must be (low, high) with 0 < low <= high [kg], got {payload_mass_range!r}")
            self._mass_range = (lo, hi)
        else:
            self._mass_range = None
        if payload_masses is not None:
            m = np.asarray(payload_masses, dtype=float)
            if m.shape != (self.num_envs,) or not (np.isfinite(m).all() and (m > 0).all()):
                raise ValueError(f"payload_masses must be finite, > 0, shape ({self.num_envs},) [kg]")
            self._mass = m.copy()
        else:
            self._mass = np.full(self.num_envs, s.params.payload_mass)
        self._p = self.model.params.vector()
        self._actuated = self.model.params.luffing == "actuated"
        N, d = self.num_envs, self.dof
        self._n_obs = 4 * d + 7
        self._w_state = s.state_layout["load_position"].stop
        self._w_step = s.step_layout["scalars"].stop
        self._sc0 = s.step_layout["scalars"].start
        self._state = np.repeat(s.initial_state[None], N, axis=0)  # (N, 2, dof)
        self._obs = np.repeat(s.initial_observation[None], N, axis=0)
        self._rec_state = np.repeat(s.initial_state_record[None], N, axis=0)
        self._rec_step = np.zeros((N, self._w_step))
        self._codes = np.zeros(N, dtype=np.int64)
        self._k = np.zeros(N, dtype=np.int64)
        self._trial = np.full(N, -1, dtype=np.int64)
        self._max_err = np.zeros(N)
        self._prev_done = np.zeros(N, dtype=bool)
        self._obs_noise = bool(np.any(s.observation_noise_std > 0))
        # disturbance tables: one shared table, or one per env when noise is on
        self._dist = s.disturbance_table[None]
        self._dist_index = np.zeros(N, dtype=np.int64)
        self._reasons = np.full(N, None, dtype=object)
        self._load_error0 = float(np.linalg.norm(self.reference.P[0] - s.initial_state_record[2 * d :]))

    # ------------------------------------------------------------------ API
    @property
    def payload_masses(self) -> np.ndarray:
        """Current per-env load masses [kg]."""
        return self._mass.copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        j = requested_trial(options, seed)
        if j is not None:
            self._trial[:] = j - 1  # _reset_envs moves every env on to trial j
        N = self.num_envs
        self._obs = np.empty((N, self._n_obs), dtype=np.float32)  # fresh: never alias a returned array
        self._rec_state = np.empty((N, self._w_state))
        self._rec_step = np.empty((N, self._w_step))
        self._reset_envs(np.ones(N, dtype=bool), fresh=True)
        self._prev_done[:] = False
        return self._observations(), self._infos()

    @property
    def step_index(self) -> np.ndarray:
        """Each env's control step k (a copy), the index of its next reference row."""
        return self._k.copy()

    @property
    def trial_index(self) -> np.ndarray:
        """Each env's trial index j (a copy)."""
        return self._trial.copy()

    def reset_envs(self, mask) -> np.ndarray:
        """Start the next trial now in the envs of ``mask`` (same-step reset).

        For adapters with same-step autoreset semantics (stable-baselines3's
        VecEnv): the masked envs restart at once and will not be reset again
        by the next ``step``.  Returns a copy of every env's observation.
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask must be a boolean array of shape ({self.num_envs},), got {mask.shape}")
        self._reset_envs(mask)
        self._prev_done[mask] = False
        return self._obs.astype(np.float32)

    def _reset_envs(self, mask: np.ndarray, fresh: bool = False) -> None:
        """Start the next trial in the envs of ``mask``: initial state, k = 0, new noise and masses.

        ``self._obs`` and the records then hold the new trials' initial values.
        Unless ``fresh`` (buffers not yet handed out), they are copied first,
        so that arrays already returned to the user never change.
        """
        s = self.setup
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        if not fresh:
            self._obs = self._obs.copy()
            self._rec_state = self._rec_state.copy()
            self._rec_step = self._rec_step.copy()
        self._trial[idx] += 1
        self._k[idx] = 0
        self._max_err[idx] = 0.0
        self._reasons[idx] = None
        self._state[idx] = s.initial_state
        self._obs[idx] = s.initial_observation
        self._rec_state[idx] = s.initial_state_record
        self._rec_step[idx] = 0.0
        self._rec_step[idx, self._sc0 + tr.S_LOAD_ERROR] = self._load_error0
        if self._mass_range is not None:
            self._mass[idx] = self.np_random.uniform(*self._mass_range, size=idx.size)
        if s.has_noise:
            if self._dist.shape[0] != self.num_envs:
                self._dist = np.repeat(s.disturbance_table[None], self.num_envs, axis=0)
                self._dist_index = np.arange(self.num_envs, dtype=np.int64)
            for i in idx:
                self._dist[i] = s.disturbance_for_trial(self.np_random)

    def step(self, actions):
        s = self.setup
        tau = actions
        N, d = self.num_envs, self.dof
        if not (
            type(tau) is np.ndarray and tau.shape == (N, d) and tau.dtype.char in "fd" and tau.flags.c_contiguous
        ):
            if isinstance(tau, (str, bytes)):
                raise ValueError(f"actions must be a numeric array of shape ({N}, {d}), got {tau!r}")
            try:
                tau = np.ascontiguousarray(np.asarray(actions, dtype=np.float64))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"actions must be a numeric array of shape ({N}, {d}) [N m, N]") from exc
            if tau.shape != (N, d):
                raise ValueError(f"actions must have shape ({N}, {d}) [N m, N], got {tau.shape}")
        if not np.isfinite(tau).all():
            bad = np.flatnonzero(~np.isfinite(tau).all(axis=1))
            raise ValueError(f"actions must be finite [N m, N]; not finite in env(s) {bad.tolist()}")
        # NEXT_STEP autoreset: envs that ended on the previous step restart now, their action ignored.
        reset_mask = self._prev_done
        active = ~reset_mask
        self._rec_state = np.empty((N, self._w_state))
        self._rec_step = np.empty((N, self._w_step))
        self._obs = np.empty((N, self._n_obs), dtype=np.float32)
        tr.transition_batch(
            self._state, tau, self._k, active, self._dist, self._dist_index, s.ref_table, self._mass,
            self._p, self._actuated, s.settings, s.action_limit, s.obs_low, s.obs_high,
            self._obs, self._rec_state, self._rec_step, self._codes, 4 * numba.get_num_threads(),
        )
        codes = self._codes
        self._k += active
        rewards = self._rec_step[:, self._sc0 + tr.S_REWARD].copy()
        terminated = codes != 0
        truncated = active & ~terminated & (self._k >= self.n_steps)
        err = self._rec_step[:, self._sc0 + tr.S_LOAD_ERROR]
        np.maximum(self._max_err, err, out=self._max_err, where=active & np.isfinite(err))
        for i in np.flatnonzero(terminated):
            self._reasons[i] = s.termination_reason(codes[i])
        if reset_mask.any():
            self._reset_envs(reset_mask, fresh=True)
            rewards[reset_mask] = 0.0
        self._prev_done = terminated | truncated
        return self._observations(), rewards, terminated, truncated, self._infos()

    @property
    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the current (q, q_dot), each (N, dof)."""
        return self._state[:, 0].copy(), self._state[:, 1].copy()

    def _observations(self) -> np.ndarray:
        if not self._obs_noise:
            return self._obs
        std = self.setup.observation_noise_std
        obs = self._obs + (self.np_random.standard_normal(self._obs.shape) * std).astype(np.float32)
        np.clip(obs, self.single_observation_space.low, self.single_observation_space.high, out=obs)
        return obs

    def _infos(self) -> dict:
        s = self.setup
        sc = self._rec_step[:, self._sc0 : self._sc0 + tr.N_SCALARS]
        stl = s.step_layout
        ones = np.ones(self.num_envs, dtype=bool)
        info = {
            "trial": self._trial.copy(),
            "t": self._k * s.dt,
            "k": self._k.copy(),
            "payload_mass": self._mass.copy(),
            "load_error": sc[:, tr.S_LOAD_ERROR],
            "cable_tensions": self._rec_step[:, stl["cable_tensions"]],
            "lateral_forces": self._rec_step[:, stl["lateral_forces"]],
            "reward_tracking": sc[:, tr.S_R_TRACK],
            "reward_effort": sc[:, tr.S_R_EFFORT],
            "reward_lateral": sc[:, tr.S_R_LATERAL],
            "cost": sc[:, tr.S_SLACK],
            "action_clipped": sc[:, tr.S_CLIPPED] > 0.0,
            "episode_max_load_error": self._max_err.copy(),
            "termination_reason": self._reasons.copy(),
        }
        for key in list(info):
            info["_" + key] = ones
        return info
