"""The native batched CPMMC env: one threaded kernel call per step for all N envs."""

from __future__ import annotations

from typing import Callable

import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..metrics import trial_metrics
from ..params import CPMMCParams
from ..trajectory import CartesianPath, JointReference
from . import layouts as lay
from . import transition as tr
from .trial import (
    TrialSetup, as_action_array, build_trial_log, check_flag, deprecated_reference_property, is_integer,
    requested_trial, trial_setup_arguments,
)


class CPMMCVectorEnv(VectorEnv):
    """N copies of ``CPMMC-v0`` stepped by one batched kernel (:func:`transition_batch`).

    Same numbers as N single :class:`CPMMCEnv` side by side (tested), with
    Gymnasium's ``NEXT_STEP`` autoreset: the step after an env ends resets it
    (its action is ignored, reward 0, terminated/truncated False).

    ## Arguments

    ```python
    envs = gym.make_vec("CPMMC-v0", num_envs=8, vectorization_mode="vector_entry_point")
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `num_envs` | int | 1 | N |
    | `payload_mass` | float | None (3000.0) | as in :class:`CPMMCEnv` |
    | `luffing` | str | None (`"fixed"`) | as in :class:`CPMMCEnv` |
    | `duration` | float | 4.0 | as in :class:`CPMMCEnv` |
    | `dt` | float | 0.01 | as in :class:`CPMMCEnv` |
    | `n_substeps` | int | 1 | as in :class:`CPMMCEnv` |
    | `disturbance` | str or callable | `"paper"` | as in :class:`CPMMCEnv` |
    | `disturbance_noise_std` | float or array | 0.0 | as in :class:`CPMMCEnv` (drawn per env) |
    | `reference` | CartesianPath | None (helix, eq. 97) | as in :class:`CPMMCEnv` |
    | `reward_weights` | dict | None | as in :class:`CPMMCEnv` |
    | `tracking_scale` | float | 0.25 | as in :class:`CPMMCEnv` |
    | `lateral_scale` | float | 1000.0 | as in :class:`CPMMCEnv` |
    | `min_tension` | float | 0.0 | as in :class:`CPMMCEnv` |
    | `terminate_on_slack` | bool | True | as in :class:`CPMMCEnv` |
    | `max_load_error` | float | 2.0 | as in :class:`CPMMCEnv` |
    | `observation_noise_std` | float or array | 0.0 | as in :class:`CPMMCEnv` |
    | `action_limits` | dict or array | None | as in :class:`CPMMCEnv` |
    | `params` | CPMMCParams | None (Table 1) | as in :class:`CPMMCEnv` |
    | `payload_mass_range` | tuple | None | `(low, high)` [kg]: each env draws its load uniformly from `self.np_random` at every reset (domain randomisation); None: every env uses `payload_mass` |
    | `payload_masses` | array | None | fixed per-env masses, shape (N,) [kg] (exclusive with the range) |
    | `record_log` | bool | True | keep each env's trial log, preallocated (N (K + 1) (5 dof + 19) floats: about 160 MB for N = 1024, K = 400) and deliver `trial_log` / `trial_metrics` at its trial's end |
    | `max_episode_steps` | int | None | truncate after this many steps (at most `duration / dt`; `gym.make_vec(..., max_episode_steps=n)` passes it) |
    | `render_mode` | str | None | must be None (no rendering) |

    ## Info

    ``infos`` holds per-env arrays, each with its Gymnasium ``_key`` mask, under
    the keys of the single env: ``q``, ``qdot``, ``q_desired``,
    ``qdot_desired``, ``qddot_desired`` (N, dof) (the desired state at each
    env's current step k), ``tau_applied``, ``tau_disturbance``,
    ``actuator_powers`` (N, dof), ``load_position``, ``load_reference``,
    ``cable_tensions``, ``lateral_forces`` (N, 3), ``slack``,
    ``action_clipped`` (N,) bool, ``payload_mass``, ``load_error``, ``t``,
    ``reward_tracking``, ``reward_effort``, ``reward_lateral``, ``cost``,
    ``constraint_tension_margin``, ``constraint_lateral_force`` (N,) float,
    ``trial``, ``k`` (N,) int64, ``termination_reason`` (object array, None
    while running), plus ``episode_max_load_error`` (running max over the
    episode).  On the step that resets an env its entries describe the new
    trial's initial state (k = 0, no forces: tau, tensions, lateral forces
    and rewards are 0).  With ``record_log``, on the step an env's trial ends
    ``infos["trial_log"]`` (object array (N,)) holds that env's trial log
    (the keys of :meth:`CPMMCEnv.trial_log`) and ``infos["trial_metrics"]``
    its :func:`cpmmc_gym.metrics.trial_metrics` dict, with the masks
    ``_trial_log`` / ``_trial_metrics`` true only for the envs that just
    ended (the keys are absent on a step where no env ended).  (Gymnasium's ``SyncVectorEnv`` over single envs carries the same
    ``trial_log`` object array, but merges the ``trial_metrics`` dicts key by
    key, as it does for every dict.)

    Randomness (payload masses drawn from ``payload_mass_range``, the
    non-repetitive disturbance noise, the observation noise) comes from the
    vector env's ``np_random``, so a seeded vector env is reproducible, but its
    noise is not that of N separately seeded single envs.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        payload_mass: float | None = None,
        luffing: str | None = None,
        duration: float = 4.0,
        dt: float = 0.01,
        n_substeps: int = 1,
        disturbance: str | Callable = "paper",
        disturbance_noise_std: float | np.ndarray = 0.0,
        reference: CartesianPath | None = None,
        reward_weights: dict | None = None,
        tracking_scale: float = 0.25,
        lateral_scale: float = 1000.0,
        min_tension: float = 0.0,
        terminate_on_slack: bool = True,
        max_load_error: float = 2.0,
        observation_noise_std: float | np.ndarray = 0.0,
        action_limits: dict | np.ndarray | None = None,
        params: CPMMCParams | None = None,
        payload_mass_range: tuple[float, float] | None = None,
        payload_masses: np.ndarray | None = None,
        record_log: bool = True,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ):
        if not (is_integer(num_envs) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("CPMMCVectorEnv does not render; use CPMMCEnv(render_mode=...)")
        self.record_log = check_flag("record_log", record_log)
        self.setup = TrialSetup(**trial_setup_arguments(locals()))
        s = self.setup
        if max_episode_steps is not None and not (is_integer(max_episode_steps) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps!r}")
        self.num_envs = int(num_envs)
        self.model = s.model
        #: the desired load path (the ``reference`` argument, or the default helix)
        self.reference_path: CartesianPath = s.reference
        #: the path on the control grid t_k, k = 0..K, with its joint-space image
        self.joint_reference: JointReference = s.joint_reference
        self.dof = self.model.dof
        self.dt = s.dt
        #: K, the number of control steps of a full trial
        self.n_steps = s.n_steps
        #: the step at which an episode is truncated (``max_episode_steps``, at most K)
        self.episode_steps = self.n_steps if max_episode_steps is None else min(int(max_episode_steps), self.n_steps)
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
            m = np.asarray(payload_masses)
            if m.dtype.kind not in "iuf":
                raise ValueError(f"payload_masses must be real numbers [kg], got dtype {m.dtype}")
            m = m.astype(float)
            if m.shape != (self.num_envs,) or not (np.isfinite(m).all() and (m > 0).all()):
                raise ValueError(f"payload_masses must be finite, > 0, shape ({self.num_envs},) [kg]")
            self._mass = m.copy()
        else:
            self._mass = np.full(self.num_envs, s.params.payload_mass)
        self._p = self.model.params.vector()
        self._actuated = self.model.params.luffing == "actuated"
        N, d = self.num_envs, self.dof
        self._n_obs = s.n_obs
        self._w_state = lay.width(s.state_layout)
        self._w_step = lay.width(s.step_layout)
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
        # per-env trial logs, preallocated once (the kernel writes its records into them)
        K = self.n_steps if self.record_log else 0
        self._log_state = np.zeros((N, K + 1, self._w_state))
        self._log_step = np.zeros((N, max(K, 1), self._w_step))

    # ------------------------------------------------------------------ API
    reference = deprecated_reference_property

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

    def reset_envs(self, mask) -> tuple[np.ndarray, dict]:
        """Start the next trial now in the envs of ``mask`` (same-step reset).

        For adapters with same-step autoreset semantics (stable-baselines3's
        VecEnv): the masked envs restart at once and will not be reset again
        by the next ``step``.  Returns a copy of every env's observation and
        the ``infos`` of every env (the masked ones describe their new
        trial's initial state, as a reset's ``info`` does).
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask must be a boolean array of shape ({self.num_envs},), got {mask.shape}")
        self._reset_envs(mask)
        self._prev_done[mask] = False
        return self._observations().astype(np.float32), self._infos()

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
        self._rec_step[idx, self._sc0 + lay.S_LOAD_ERROR] = s.initial_load_error
        if self.record_log:
            self._log_state[idx, 0] = s.initial_state_record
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
            and np.isfinite(tau).all()
        ):
            tau = as_action_array(actions, (N, d), "actions")
        # NEXT_STEP autoreset: envs that ended on the previous step restart now, their action ignored.
        reset_mask = self._prev_done
        active = ~reset_mask
        self._rec_state = np.empty((N, self._w_state))
        self._rec_step = np.empty((N, self._w_step))
        self._obs = np.empty((N, self._n_obs), dtype=np.float32)
        tr.transition_batch(
            self._state, tau, self._k, active, self._dist, self._dist_index, s.ref_table, self._mass,
            self._p, self._actuated, s.settings, s.action_limit, s.obs_low, s.obs_high,
            self._obs, self._rec_state, self._rec_step, self._codes, self.record_log, self._log_state,
            self._log_step, 4 * numba.get_num_threads(),
        )
        codes = self._codes
        self._k += active
        rewards = self._rec_step[:, self._sc0 + lay.S_REWARD].copy()
        terminated = codes != 0
        truncated = active & ~terminated & (self._k >= self.episode_steps)
        err = self._rec_step[:, self._sc0 + lay.S_LOAD_ERROR]
        np.maximum(self._max_err, err, out=self._max_err, where=active & np.isfinite(err))
        for i in np.flatnonzero(terminated):
            self._reasons[i] = s.termination_reason(codes[i])
        ended = terminated | truncated
        logs = self._trial_logs(ended) if self.record_log and ended.any() else None
        if reset_mask.any():
            self._reset_envs(reset_mask, fresh=True)
            rewards[reset_mask] = 0.0
        self._prev_done = ended
        infos = self._infos()
        if logs is not None:
            infos.update(logs)
        return self._observations(), rewards, terminated, truncated, infos

    def _trial_logs(self, ended: np.ndarray) -> dict:
        """``trial_log`` and ``trial_metrics`` object arrays (with masks) for the envs that just ended."""
        N = self.num_envs
        log_arr = np.full(N, None, dtype=object)
        met_arr = np.full(N, None, dtype=object)
        for i in np.flatnonzero(ended):
            log = build_trial_log(
                self.setup, self._log_state[i], self._log_step[i], int(self._k[i]), self._reasons[i],
                int(self._trial[i]), float(self._mass[i]),
            )
            log_arr[i] = log
            met_arr[i] = trial_metrics(log, self.dt)
        return {"trial_log": log_arr, "_trial_log": ended.copy(), "trial_metrics": met_arr,
                "_trial_metrics": ended.copy()}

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
        sc = self._rec_step[:, self._sc0 : self._sc0 + lay.N_SCALARS]
        stl, sl, de = s.step_layout, s.state_layout, s.desired_layout
        desired = s.desired_table[self._k]  # (N, desired columns) at each env's current step
        rs, rp = self._rec_state, self._rec_step
        ones = np.ones(self.num_envs, dtype=bool)
        info = {
            "trial": self._trial.copy(),
            "t": self._k * s.dt,
            "k": self._k.copy(),
            "payload_mass": self._mass.copy(),
            "q": rs[:, sl["q"]],
            "qdot": rs[:, sl["qdot"]],
            "load_position": rs[:, sl["load_position"]],
            "q_desired": desired[:, de["q_desired"]],
            "qdot_desired": desired[:, de["qdot_desired"]],
            "qddot_desired": desired[:, de["qddot_desired"]],
            "load_reference": desired[:, de["load_reference"]],
            "load_error": sc[:, lay.S_LOAD_ERROR],
            "tau_applied": rp[:, stl["tau"]],
            "tau_disturbance": rp[:, stl["tau_disturbance"]],
            "cable_tensions": rp[:, stl["cable_tensions"]],
            "lateral_forces": rp[:, stl["lateral_forces"]],
            "actuator_powers": rp[:, stl["actuator_powers"]],
            "reward_tracking": sc[:, lay.S_R_TRACK],
            "reward_effort": sc[:, lay.S_R_EFFORT],
            "reward_lateral": sc[:, lay.S_R_LATERAL],
            "slack": sc[:, lay.S_SLACK] > 0.0,
            "cost": sc[:, lay.S_SLACK],
            "constraint_tension_margin": sc[:, lay.S_MIN_TENSION] - s.min_tension,
            "constraint_lateral_force": sc[:, lay.S_MAX_LATERAL],
            "action_clipped": sc[:, lay.S_CLIPPED] > 0.0,
            "episode_max_load_error": self._max_err.copy(),
            "termination_reason": self._reasons.copy(),
        }
        for key in list(info):
            info["_" + key] = ones
        return info
