"""The native batched CPMMC env: one threaded kernel call per step for all N envs."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import transition as tr
from .trial import TrialSetup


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
    ``termination_reason`` (object array, None while running).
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
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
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
        self.n_steps = s.n_steps
        self.single_action_space = spaces.Box(
            -s.action_limit.astype(np.float32), s.action_limit.astype(np.float32), dtype=np.float32
        )
        self.single_observation_space = spaces.Box(
            s.obs_low.astype(np.float32), s.obs_high.astype(np.float32), dtype=np.float32
        )
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.observation_structure = dict(s.layout)
        if payload_mass_range is not None and payload_masses is not None:
            raise ValueError("give payload_mass_range or payload_masses, not both")
        if payload_mass_range is not None:
            lo, hi = (float(x) for x in payload_mass_range)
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
        self._rows = 2 * s.n_substeps
        self._stage = np.arange(self._rows + 1)
        self._q = np.zeros((N, d))
        self._qdot = np.zeros((N, d))
        self._obs = np.zeros((N, 4 * d + 7))
        self._scalars = np.zeros((N, tr.N_SCALARS))
        self._tensions = np.zeros((N, 3))
        self._lateral = np.zeros((N, 3))
        self._power = np.zeros((N, d))
        self._P_start = np.zeros((N, 3))
        self._P = np.zeros((N, 3))
        self._k = np.zeros(N, dtype=np.int64)
        self._trial = np.full(N, -1, dtype=np.int64)
        self._max_err = np.zeros(N)
        self._prev_done = np.zeros(N, dtype=bool)
        self._tables = None  # per-env disturbance tables when noise is on
        self._reasons = np.full(N, None, dtype=object)

    # ------------------------------------------------------------------ API
    @property
    def payload_masses(self) -> np.ndarray:
        """Current per-env load masses [kg]."""
        return self._mass.copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"trial"}
        if unknown:
            raise ValueError(f"reset options must be among ['trial'], got {sorted(unknown)}")
        if "trial" in options:
            j = options["trial"]
            if not (isinstance(j, (int, np.integer)) and j >= 0):
                raise ValueError(f"options['trial'] must be an integer >= 0, got {j!r}")
            self._trial[:] = j - 1
        elif seed is not None:
            self._trial[:] = -1  # a seeded reset starts a new experiment at trial 0
        self._reset_envs(np.ones(self.num_envs, dtype=bool))
        self._prev_done[:] = False
        return self._obs.astype(np.float32), self._infos()

    def _reset_envs(self, mask: np.ndarray) -> None:
        s = self.setup
        ref = self.reference
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        self._trial[idx] += 1
        self._k[idx] = 0
        self._max_err[idx] = 0.0
        self._reasons[idx] = None
        self._q[idx] = ref.q[0]
        self._qdot[idx] = ref.q_dot[0]
        self._P[idx] = ref.P[0]
        self._obs[idx] = 0.0
        lay = s.layout
        self._obs[np.ix_(idx, np.arange(lay["q"].start, lay["q"].stop))] = ref.q[0]
        self._obs[np.ix_(idx, np.arange(lay["qdot"].start, lay["qdot"].stop))] = ref.q_dot[0]
        if self._mass_range is not None:
            self._mass[idx] = self.np_random.uniform(*self._mass_range, size=idx.size)
        if s.has_noise:
            if self._tables is None:
                self._tables = np.repeat(s.disturbance_table[None], self.num_envs, axis=0)
            for i in idx:
                self._tables[i] = s.disturbance_for_trial(self.np_random)

    def step(self, actions):
        s = self.setup
        ref = self.reference
        try:
            tau = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"actions must be a numeric array of shape ({self.num_envs}, {self.dof})") from exc
        if tau.shape != (self.num_envs, self.dof):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.dof}) [N m, N], got {tau.shape}")
        if not np.isfinite(tau).all():
            raise ValueError("actions must be finite")
        clipped = np.clip(tau, -s.action_limit, s.action_limit)
        was_clipped = (clipped != tau).any(axis=1)
        k = self._k
        rows = k[:, None] * self._rows + self._stage[None, :]
        if self._tables is None:
            dist = s.disturbance_table[rows]
        else:
            dist = self._tables[np.arange(self.num_envs)[:, None], rows]
        k1 = np.minimum(k + 1, self.n_steps)
        tr.transition_batch(
            self._q, self._qdot, clipped, dist, self._mass, self._p, self._actuated, s.dt, s.n_substeps,
            ref.q[k1], ref.q_dot[k1], ref.P[k1], ref.P_dot[k1], s.phase[k1],
            s.action_limit, s.settings, s.obs_low, s.obs_high,
            self._obs, self._scalars, self._tensions, self._lateral, self._power, self._P_start, self._P,
        )
        sc = self._scalars
        codes = sc[:, tr.S_CODE].astype(np.int64)
        self._k = k1
        rewards = sc[:, tr.S_REWARD].copy()
        terminated = codes != 0
        truncated = (~terminated) & (k1 >= self.n_steps)
        err = sc[:, tr.S_LOAD_ERROR]
        self._max_err = np.where(np.isfinite(err), np.maximum(self._max_err, err), self._max_err)
        for i in np.flatnonzero(terminated):
            self._reasons[i] = s.termination_reason(codes[i])
        # NEXT_STEP autoreset: envs that ended on the previous step restart now.
        reset_mask = self._prev_done
        if reset_mask.any():
            self._reset_envs(reset_mask)
            rewards[reset_mask] = 0.0
            terminated[reset_mask] = False
            truncated[reset_mask] = False
            was_clipped[reset_mask] = False
        self._prev_done = terminated | truncated
        infos = self._infos()
        infos["action_clipped"] = was_clipped
        infos["_action_clipped"] = np.ones(self.num_envs, dtype=bool)
        return self._obs.astype(np.float32), rewards, terminated, truncated, infos

    def _infos(self) -> dict:
        s = self.setup
        sc = self._scalars
        ones = np.ones(self.num_envs, dtype=bool)
        info = {
            "trial": self._trial.copy(),
            "t": self._k * s.dt,
            "k": self._k.copy(),
            "payload_mass": self._mass.copy(),
            "load_error": sc[:, tr.S_LOAD_ERROR].copy(),
            "cable_tensions": self._tensions.copy(),
            "lateral_forces": self._lateral.copy(),
            "reward_tracking": sc[:, tr.S_R_TRACK].copy(),
            "reward_effort": sc[:, tr.S_R_EFFORT].copy(),
            "reward_lateral": sc[:, tr.S_R_LATERAL].copy(),
            "cost": sc[:, tr.S_SLACK].copy(),
            "episode_max_load_error": self._max_err.copy(),
            "termination_reason": self._reasons.copy(),
        }
        for key in list(info):
            info["_" + key] = ones
        return info
