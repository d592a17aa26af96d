"""The native batched CPMMC env: one threaded kernel call per step for all N envs."""

from __future__ import annotations

import gc
import sys
from contextlib import contextmanager
from typing import TYPE_CHECKING, Callable

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..elastic_batch import ELASTIC_SCRATCH, prepare_block_kernels
from ..integrator import MOTION_SCRATCH, RK4_SCRATCH
from ..metrics import batch_metrics
from ..params import CPMMCParams
from ..status import termination_reason
from ..trajectory import CartesianPath, JointReference
from . import layouts as lay
from .cpmmc_env import ROPE_INFO_KEYS
from . import transition as tr
from ..actuators import ActuatorDynamics, ActuatorState
from .task_observation import TaskObservation

if TYPE_CHECKING:
    from ..tasks import Task, TaskDistribution, TaskSuite
from .task_source import TaskSource, check_task_arguments, max_steps_of, task_tables
from .trial import (
    TrialSetup, as_action_array, build_trial_logs, check_flag, deprecated_reference_property, is_integer,
    requested_trial, trial_setup_arguments,
)


class CPMMCVectorEnv(VectorEnv):
    """N copies of ``CPMMC-v0`` stepped by one batched kernel (:func:`~cpmmc_gym.envs.transition.vector_step_kernel`).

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
    | `n_substeps` | int | None | as in :class:`CPMMCEnv` (elastic: the rule at the lightest load the envs can get) |
    | `disturbance` | str or callable | `"paper"` | as in :class:`CPMMCEnv` |
    | `disturbance_noise_std` | float or array | 0.0 | as in :class:`CPMMCEnv` (drawn per env) |
    | `reference` | CartesianPath | None (helix, eq. 97) | as in :class:`CPMMCEnv` |
    | `reward_weights` | dict | None | as in :class:`CPMMCEnv` |
    | `tracking_scale` | float | 0.25 | as in :class:`CPMMCEnv` |
    | `lateral_scale` | float | 1000.0 | as in :class:`CPMMCEnv` |
    | `slewing_tracking_scale` | float | 0.01 | as in :class:`CPMMCEnv` |
    | `min_tension` | float | 0.0 | as in :class:`CPMMCEnv` |
    | `terminate_on_slack` | bool | None | as in :class:`CPMMCEnv` (None: True rigid, False elastic) |
    | `max_load_error` | float | 2.0 | as in :class:`CPMMCEnv` |
    | `observation_noise_std` | float or array | 0.0 | as in :class:`CPMMCEnv` |
    | `action_limits` | dict or array | None | as in :class:`CPMMCEnv` |
    | `params` | CPMMCParams | None (Table 1) | as in :class:`CPMMCEnv` |
    | `nominal_params` | CPMMCParams | None | as in :class:`CPMMCEnv`; each env's nominal load is its plant load times `nominal_params.payload_mass / params.payload_mass` |
    | `payload_mass_range` | tuple | None | `(low, high)` [kg]: each env draws its load uniformly from `self.np_random` at every reset (domain randomisation); None: every env uses `payload_mass` |
    | `payload_masses` | array | None | fixed per-env masses, shape (N,) [kg] (exclusive with the range) |
    | `record_log` | bool | True | keep each env's trial log, preallocated (N (K + 1) (5 dof + 19) floats: about 160 MB for N = 1024, K = 400) and deliver `trial_log` / `trial_metrics` at its trial's end; when all envs end at the same step their logs get these buffers, not a copy, and the env goes on in a second set (reused once those logs are dropped): up to twice that memory |
    | `copy` | bool | True | as Gymnasium's vector envs: return copies (obs, rewards, flags and every `infos` array are the caller's and never change; the observation and info arrays of an earlier step are written again only once nothing outside the env holds them or a view of them); False: return the env's own preallocated buffers, valid until the next `step`, `reset` or `reset_envs` overwrites them (no per-step allocation; for adapters that read or copy what they need at once) |
    | `max_episode_steps` | int | None | truncate after this many steps (at most `duration / dt`; `gym.make_vec(..., max_episode_steps=n)` passes it) |
    | `render_mode` | str | None | must be None (no rendering) |
    | `cable` | str | None (`"rigid"`) | as in :class:`CPMMCEnv`: `"rigid"` or `"elastic"` |
    | `rope_stiffness` | float | None (1.8e7) | as in :class:`CPMMCEnv` (elastic only) |
    | `rope_damping` | float | None (0.02) | as in :class:`CPMMCEnv` (elastic only) |
    | `winch_mass` | float | None (1000.0) | as in :class:`CPMMCEnv` (elastic only) |
    | `actuator_dynamics` | ActuatorDynamics | None | as in :class:`CPMMCEnv` (friction and lag, every env) |
    | `task` | Task, TaskSuite, TaskDistribution or str | None | as in :class:`CPMMCEnv`, per env: env i of N takes a fixed suite's tasks i, i + N, ...; a distribution is sampled per env and trial; `payload_mass_range` and `payload_masses` must then be None; `infos["task_index"]` (-1 if sampled), `env.tasks` the current tasks; the buffers are sized to the longest task (`n_steps`) |
    | `reference_preview` | tuple of int | None | as in :class:`CPMMCEnv` |

    ## Info

    ``infos`` holds per-env arrays, each with its Gymnasium ``_key`` mask, under
    the keys of the single env: ``q``, ``qdot``, ``q_desired``,
    ``qdot_desired``, ``qddot_desired`` (N, dof) (the desired state at each
    env's current step k), ``tau_applied``, ``tau_disturbance``,
    ``actuator_powers`` (N, dof), ``load_position``, ``load_reference``,
    ``cable_tensions``, ``lateral_forces`` (N, 3), ``slack``,
    ``action_clipped`` (N,) bool, ``payload_mass``, ``load_error``, ``t``,
    ``reward_tracking``, ``reward_effort``, ``reward_lateral``, ``reward_slewing``, ``cost``,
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

    On the elastic plant (``cable="elastic"``) ``infos`` also holds the per-rope
    entries of :class:`CPMMCEnv` (``rope_stretch``, ``rope_slack``,
    ``rope_peak_tension``, ``rope_snaps``, (N, 3)) and its trial logs and
    metrics the rope keys; each env starts in the equilibrium of its own load.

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
        n_substeps: int | None = None,
        disturbance: str | Callable = "paper",
        disturbance_noise_std: float | np.ndarray = 0.0,
        reference: CartesianPath | None = None,
        reward_weights: dict | None = None,
        tracking_scale: float = 0.25,
        lateral_scale: float = 1000.0,
        slewing_tracking_scale: float = 0.01,
        min_tension: float = 0.0,
        terminate_on_slack: bool | None = None,
        max_load_error: float = 2.0,
        observation_noise_std: float | np.ndarray = 0.0,
        action_limits: dict | np.ndarray | None = None,
        params: CPMMCParams | None = None,
        nominal_params: CPMMCParams | None = None,
        payload_mass_range: tuple[float, float] | None = None,
        payload_masses: np.ndarray | None = None,
        record_log: bool = True,
        copy: bool = True,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        cable: str | None = None,
        rope_stiffness: float | None = None,
        rope_damping: float | None = None,
        winch_mass: float | None = None,
        actuator_dynamics: ActuatorDynamics | None = None,
        task: Task | TaskSuite | TaskDistribution | str | None = None,
        reference_preview: tuple[int, ...] | None = None,
    ):
        if task is not None:
            check_task_arguments(locals())  # before the setup: the task defines these
            if payload_mass_range is not None or payload_masses is not None:
                raise ValueError("payload_mass_range and payload_masses are defined by the task: with task= "
                                 "leave them None")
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
        if s.elastic and n_substeps is None:
            # the sub-step rule at the lightest load an env can get (its rope modes are the fastest)
            lightest = self._mass.min() if self._mass_range is None else self._mass_range[0]
            n_sub = s.plant_substeps(lightest)
            if n_sub != s.n_substeps:
                args = trial_setup_arguments(locals())
                args["n_substeps"] = n_sub
                self.setup = s = TrialSetup(**args)
        #: the nominal load over the true load: controllers are told the nominal mass (issue 9 model error)
        self._nominal_mass_ratio = float(self.model.payload_mass / s.params.payload_mass)
        self._actuated = self.model.params.luffing == "actuated"
        if s.elastic:
            prepare_block_kernels()  # the elastic plant's vectorised chunk (compiled on first use, not at import)
        N, d = self.num_envs, self.dof
        # tasks (docs/model.md s. 12.6): one per env and trial, its tables in row i of the per-env tables below
        self.task_source = TaskSource(task, s.params) if task is not None else None
        self._task_tables = [None] * N
        self._task_count = np.zeros(N, dtype=np.int64)
        self._times = s.times_ro
        if self.task_source is not None:
            self.n_steps = max_steps_of(self.task_source, s.dt)
            self._times = np.arange(self.n_steps + 1) * s.dt
            self._times.flags.writeable = False
            if max_episode_steps is not None:
                self.episode_steps = int(max_episode_steps)
            else:
                self.episode_steps = self.n_steps
        # the plant's true parameters, one row shared or one per env (tasks); self.model is the nominal model
        self._p_table = np.repeat(s.params.vector()[None], N if self.task_source is not None else 1, axis=0)
        self._p_index = np.arange(N, dtype=np.int64) if self.task_source is not None else np.zeros(N, dtype=np.int64)
        self._p = self._p_table[0]
        self._nominal_mass = self._mass * self._nominal_mass_ratio  # the loads controllers are told [kg]
        self._trial_steps = np.full(N, self.n_steps, dtype=np.int64)  # each env's K of its current trial
        self._obs_std = np.broadcast_to(np.asarray(s.observation_noise_std, dtype=np.float64), (s.n_obs,)).copy()
        self._obs_std_env = None  # (N, 1) with tasks: each env's task's observation noise
        # friction and actuator lag of the plant (s. 13), unknown to the nominal model
        self._actuators = ActuatorState(d, N, s.dt)
        if actuator_dynamics is not None:
            self._actuators.configure(np.arange(N), actuator_dynamics)
        if reference_preview is not None:
            self._task_obs = TaskObservation(d, reference_preview, s.obs_low_f32, s.obs_high_f32, N, s.dt)
        else:
            self._task_obs = None
        self.single_action_space = spaces.Box(
            -s.action_limit.astype(np.float32), s.action_limit.astype(np.float32), dtype=np.float32
        )
        if self._task_obs is not None:
            self.single_observation_space = spaces.Box(self._task_obs.low, self._task_obs.high, dtype=np.float32)
            self.observation_structure = dict(self._task_obs.layout)
        else:
            self.single_observation_space = spaces.Box(s.obs_low_f32, s.obs_high_f32, dtype=np.float32)
            self.observation_structure = dict(s.layout)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.copy = check_flag("copy", copy)
        self._n_obs = s.n_obs
        self._action_shape = (N, d)
        # --- the kernel's buffers, preallocated once (layouts in cpmmc_gym/envs/layouts.py)
        self._state = np.empty((2, s.state_width, N))  # q, q_dot (elastic: then P, P_dot) as SoA: (2, W, N)
        self._state[:] = s.initial_state[:, :, None]
        self._obs = np.repeat(s.initial_observation[None], N, axis=0)
        self._info = np.repeat(s.initial_info_record[None], N, axis=0)  # (N, info record)
        self._rewards = np.zeros(N)
        self._terminated = np.zeros(N, dtype=bool)
        self._truncated = np.zeros(N, dtype=bool)
        self._slack = np.zeros(N, dtype=bool)
        self._clipped = np.zeros(N, dtype=bool)
        self._codes = np.zeros(N, dtype=np.int64)
        self._k = np.zeros(N, dtype=np.int64)
        self._trial = np.full(N, -1, dtype=np.int64)
        self._pending = np.zeros(N, dtype=bool)  # ended on the last step: NEXT_STEP autoreset on this one
        self._n_pending = 0
        self._episode_steps = np.full(N, self.episode_steps, dtype=np.int64)
        self._obs_noise = bool(np.any(s.observation_noise_std > 0))
        # reference tables (R, K + 1, .) and disturbance tables (T, ., dof), env i reads table index[i]:
        # one shared table each today; one per env when noise is on (disturbance)
        if self.task_source is None:
            # writable copies, typed like the task tables: read-only ones would compile a second specialization
            # of the whole vector step kernel (cold compile time)
            self._ref = np.array(s.ref_table[None])
            self._ref_index = np.zeros(N, dtype=np.int64)
            self._dist = np.array(s.disturbance_table[None])
            self._dist_index = np.zeros(N, dtype=np.int64)
        else:
            rows = self.n_steps * 2 * s.n_substeps + 1
            self._ref = np.zeros((N, self.n_steps + 1, s.ref_table.shape[1]))
            self._ref_index = np.arange(N, dtype=np.int64)
            self._dist = np.zeros((N, rows, d))
            self._dist_index = np.arange(N, dtype=np.int64)
            self._obs_std_env = np.zeros((N, 1))
        self._reasons = np.full(N, None, dtype=object)
        # per-env trial logs, preallocated once (the kernel writes its rows into them)
        K = self.n_steps if self.record_log else 0
        # time major (step, env, column): a step writes one contiguous block (transition module docstring)
        self._log_state = np.zeros((K + 1, N, lay.width(s.state_layout)))
        self._log64 = np.zeros((max(K, 1), N, lay.width(s.log_step64_layout)))
        self._log32 = np.zeros((max(K, 1), N, lay.width(s.log_step32_layout)), dtype=np.float32)
        self._spare_logs = None  # the buffers last given to the logs of an end of all envs (_hand_off_logs)
        # copy=True: the last two sets of (obs, info) output arrays with their forms as made (_copy_outputs)
        self._spare_out = []
        # each chunk's block scratch of the chunk kernels, zeros once, kept from step to step (rk4_chunk)
        n_chunks = -(-N // tr.CHUNK)
        self._block_scratch = np.zeros((n_chunks, ELASTIC_SCRATCH if s.elastic else RK4_SCRATCH))
        self._motion_scratch = np.zeros((n_chunks, MOTION_SCRATCH))
        self._threads_args = None
        self._no_copy_out = (np.empty((0, self._obs.shape[1]), self._obs.dtype), np.empty((0, self._info.shape[1])))
        self._build_views()

    # ------------------------------------------------------------------ API
    reference = deprecated_reference_property

    @property
    def payload_masses(self) -> np.ndarray:
        """Current per-env load masses of the plant [kg] (the nominal ones, which ``info`` reports, are these
        times ``nominal_params.payload_mass / params.payload_mass``)."""
        return self._mass.copy()

    @property
    def true_params(self) -> CPMMCParams:
        """The plant's true parameters, for analysis only (controllers get :attr:`model`, the nominal model).

        With ``task=`` each env has its own: see :attr:`tasks` (``Task.true_params``)."""
        return self.setup.params

    @property
    def tasks(self) -> list:
        """Each env's current :class:`~cpmmc_gym.tasks.Task` (None without ``task=``)."""
        return [None if t is None else t.task for t in self._task_tables]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        j = requested_trial(options, seed)
        if seed is not None:
            self._task_count[:] = 0  # a seeded reset starts each env's task sequence anew (as the single env)
        if j is not None:
            self._trial[:] = j - 1  # the reset moves every env on to trial j
        self._reset_envs(np.ones(self.num_envs, dtype=bool))
        obs, infos = self._outputs()
        return obs, infos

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
        by the next ``step``.  Returns every env's observation and the
        ``infos`` of every env (the masked ones describe their new trial's
        initial state, as a reset's ``info`` does), under the env's ``copy``
        policy.
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask must be a boolean array of shape ({self.num_envs},), got {mask.shape}")
        self._reset_envs(mask)
        return self._outputs()

    def _draw_for_new_trials(self, idx: np.ndarray) -> None:
        """What Python draws for the envs ``idx`` that start a trial: masses, disturbance noise; reason None."""
        s = self.setup
        self._reasons[idx] = None
        self._actuators.reset(idx)
        if self.task_source is not None:
            for i in idx:
                self._install_task(int(i))
            return
        if self._mass_range is not None:
            self._mass[idx] = self.np_random.uniform(*self._mass_range, size=idx.size)
            self._nominal_mass[idx] = self._mass[idx] * self._nominal_mass_ratio
        if s.has_noise:
            if self._dist.shape[0] != self.num_envs:
                self._dist = np.repeat(s.disturbance_table[None], self.num_envs, axis=0)
                self._dist_index = np.arange(self.num_envs, dtype=np.int64)
            for i in idx:
                self._dist[i] = s.disturbance_for_trial(self.np_random)

    def _install_task(self, i: int) -> None:
        """Env i's next task: picked from the source, its tables written into env i's rows."""
        task, index = self.task_source.pick(self.np_random, i, int(self._task_count[i]), self.num_envs)
        self._task_count[i] += 1
        t = task_tables(self.setup, task, max(int(self._trial[i]) + 1, 0), index, self.n_steps)
        if t.rope is not None and not np.array_equal(t.rope, self.setup.rope):
            raise ValueError("the vector env runs one rope for every env: a task's rope_stiffness must equal the "
                             "env's; tasks of different rope stiffness run in the single env (CPMMCEnv(task=...))")
        self._task_tables[i] = t
        self._ref[i] = t.ref_table
        self._dist[i] = t.dist_table
        self._p_table[i] = t.plant_vector
        self._mass[i] = t.plant_mass
        self._nominal_mass[i] = t.nominal_mass
        self._trial_steps[i] = t.n_steps
        self._episode_steps[i] = min(t.n_steps, self.episode_steps)
        self._obs_std_env[i] = t.observation_noise_std
        self._actuators.configure(i, t.actuators)

    def _reset_envs(self, mask: np.ndarray) -> None:
        """Start the next trial in the envs of ``mask`` now: initial state, k = 0, new noise and masses."""
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        self._draw_for_new_trials(idx)
        tr.vector_reset_kernel(
            mask, self._state, self._k, self._trial, self._ref, self._ref_index, self._mass, self._p_table,
            self._p_index, self._actuated,
            self.setup.settings, self.setup.obs_low, self.setup.obs_high, self._obs, self._info, self.record_log, self._log_state, self.setup.rope,
        )
        self._rewards[idx] = 0.0
        self._terminated[idx] = False
        self._truncated[idx] = False
        self._slack[idx] = False
        self._clipped[idx] = False
        self._codes[idx] = 0
        self._pending[idx] = False
        self._n_pending = int(np.count_nonzero(self._pending))

    def step(self, actions):
        a = actions
        # the kernel sees float64 only (one compiled specialization); float32 is converted, anything else validated
        if not (type(a) is np.ndarray and a.shape == self._action_shape and a.dtype.char in "fd"
                and a.flags.c_contiguous):
            a = as_action_array(actions, self._action_shape, "actions")
        elif a.dtype.char == "f":
            a = a.astype(np.float64)
        # NEXT_STEP autoreset: envs that ended on the previous step restart in the kernel, their action ignored
        if self._n_pending:
            self._draw_for_new_trials(np.flatnonzero(self._pending))
        if self._actuators.active:  # friction and lag act between the command and the joints (s. 13)
            limit = self.setup.action_limit
            a = np.clip(a, -limit, limit)
            qdot = self._state[1, : self.dof].T
            if self._n_pending:  # envs that restart now ignore their action: their drives do not see it
                run = np.flatnonzero(~self._pending)
                a[run] = self._actuators.apply(a[run], qdot[run], index=run)
            else:
                a = self._actuators.apply(a, qdot)
        # copy=True: the kernel copies each chunk's observations and info rows out as it finishes them
        obs_out, info_out = self._copy_outputs() if self.copy else self._no_copy_out
        n_ended = tr.vector_step_kernel(a, *self._step_args, obs_out, info_out)
        if n_ended < 0:
            as_action_array(actions, self._action_shape, "actions")  # raises, naming the envs
            raise ValueError("actions must be finite [N m, N]")
        self._n_pending = n_ended
        logs = None
        if n_ended:
            ended = self._pending
            done = np.flatnonzero(self._terminated)
            codes = self._codes[done]
            for code in np.unique(codes).tolist():  # one lookup per code, not per env (a thousand at a trial end)
                self._reasons[done[codes == code]] = termination_reason(code)
            if self.record_log:
                logs = self._trial_logs(ended)
        obs, infos = self._outputs(stepped=True, obs=obs_out, info=info_out)
        if logs is not None:
            infos.update(logs)
        if self.copy:
            return obs, self._rewards.copy(), self._terminated.copy(), self._truncated.copy(), infos
        return obs, self._rewards, self._terminated, self._truncated, infos

    def _copy_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """``copy=True``: the arrays the step kernel copies this step's observations and info rows into.

        The (obs, info) arrays of one of the last two sets returned, once nothing outside the env holds
        them or a view of them (an RL loop drops a step's outputs, and a wrapper that keeps the last step's,
        as :class:`~cpmmc_gym.wrappers.ResidualVectorWrapper` does, drops the ones before) and their shape,
        strides, dtype and writeable flag are as made (the caller owned them and may have changed those):
        the kernel overwrites every row of both.  Else new ones.  A weak reference does not hold an array:
        through it, a released array may be seen written again.  Why: memory just used is in the caches,
        new arrays are fresh memory (README, "Benchmarks (speed)").
        """
        spares = self._spare_out
        for j, (arrays, made) in enumerate(spares):
            if _reference_counts(arrays) == [_OWN_REFERENCES, _OWN_REFERENCES] and _array_forms(arrays) == made:
                entry = spares.pop(j)
                break
        else:
            arrays = (np.empty_like(self._obs), np.empty_like(self._info))
            entry = (arrays, _array_forms(arrays))
            if len(spares) >= _SPARE_OUTPUTS:
                spares.pop(0)  # the oldest set: whoever holds it keeps it
        spares.append(entry)  # the newest last
        return entry[0]

    def _trial_logs(self, ended: np.ndarray) -> dict:
        """``trial_log`` and ``trial_metrics`` object arrays (with masks) for the envs that just ended."""
        with _collector_paused():
            return self._build_trial_logs(ended)

    def _build_trial_logs(self, ended: np.ndarray) -> dict:
        s = self.setup
        idx = np.flatnonzero(ended)
        k = self._k[idx]
        tasks = None if self.task_source is None else [self._task_tables[i] for i in idx]
        # the task envs' logs view each trial's own table: the next trial overwrites the env's rows of self._ref
        # all envs ended at the same step: their logs get the buffers themselves, the next trials spare ones
        give = idx.size == self.num_envs and bool(np.all(k == k[0]))
        groups = []  # the rows the logs view, per group of envs that ended at the same step
        logs = build_trial_logs(
            s, self._log_state, self._log64, self._log32, idx, k, self._reasons[idx], self._trial[idx],
            self._nominal_mass[idx], ref_tables=None if tasks is None else [t.ref_table for t in tasks],
            plant_masses=self._mass[idx], times=self._times,
            extras=None if tasks is None else [{"task": t.task.to_dict(), "task_index": t.index} for t in tasks],
            give_buffers=give, rows_out=groups,
        )
        # one metrics call per trial end (a call costs about 25 us): with one group of envs that ended at the same
        # step (all envs in step, or staggered in groups) on the rows its logs view, side by side and just read,
        # where the buffers hold them a whole row of all envs apart; with several groups on the buffers (the same
        # values either way)
        if len(groups) == 1:
            _, _, ls, lp, l32 = groups[0]
            rows, ref_index = np.arange(idx.size), self._ref_index[idx]
        else:
            ls, lp, l32 = self._log_state, self._log64, self._log32
            rows, ref_index = idx, self._ref_index
        metrics = batch_metrics(s.log_columns, self.dt, rows, k + 1, k, ls, lp, l32, self._ref, ref_index,
                                self._mass[idx], threaded=True)
        log_arr = np.empty(self.num_envs, dtype=object)  # all None (np.full is slower)
        met_arr = np.empty(self.num_envs, dtype=object)
        for i, log, met in zip(idx.tolist(), logs, metrics):
            log_arr[i] = log
            met_arr[i] = met
        if give:
            self._hand_off_logs()
        return {"trial_log": log_arr, "_trial_log": ended.copy(), "trial_metrics": met_arr,
                "_trial_metrics": ended.copy()}

    def _hand_off_logs(self) -> None:
        """Go on in spare log buffers: the current ones now belong to the logs of the trials just ended.

        The spares are the buffers given at the end before, once no log views them any more (an RL loop
        drops its logs; a log kept forever keeps its buffers), else new ones.  So a run of trials that
        all end together never copies its logs: a copy of every env's rows is a pass over the whole
        buffers, page faults included, at every end.
        """
        given = (self._log_state, self._log64, self._log32)
        spare = self._spare_logs
        if spare is None or any(n > _OWN_REFERENCES for n in _reference_counts(spare)):
            spare = tuple(np.empty_like(b) for b in given)  # every row is written before a log reads it
        self._spare_logs = given
        self._log_state, self._log64, self._log32 = spare
        self._build_views()

    @property
    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the current (q, q_dot), each (N, dof)."""
        d = self.dof
        return self._state[0, :d].T.copy(), self._state[1, :d].T.copy()

    # ------------------------------------------------------------ internals
    def _build_views(self) -> None:
        """The kernel's argument tuple and the info entries over the env's own buffers (bound once)."""
        s = self.setup
        self._step_args = (
            self._state, self._k, self._trial, self._pending, self._dist, self._dist_index, self._ref,
            self._ref_index, self._mass, self._episode_steps, self._p_table, self._p_index, self._actuated,
            s.settings, s.action_limit,
            s.obs_low, s.obs_high, self._obs, self._info, self._rewards, self._terminated, self._truncated,
            self._slack, self._clipped, self._codes, self.record_log, self._log_state, self._log64, self._log32,
            self._block_scratch, self._motion_scratch, s.rope,
        )
        self._all_true = np.ones(self.num_envs, dtype=bool)
        self._all_true.flags.writeable = False
        self._info_index, self._info_masks = self._info_plan()
        self._own_views = self._info_views(self._info, self._k, self._trial, self._slack, self._clipped,
                                           self._reasons)

    def _info_plan(self) -> tuple[tuple, dict]:
        """The info record's ``infos`` entries as (key, index) pairs, in the order of ``infos``, and the dict of
        their ``_key`` masks and those of the five entries before them (made once: about half the cost of an
        ``infos`` dict was finding its columns)."""
        il = self.setup.info_layout
        sc = il["scalars"].start
        every = slice(None)
        plan = [(key, (every, il[key].start))
                for key in ("t", "payload_mass", "episode_max_load_error", "constraint_tension_margin")]
        plan += [(key, (every, il[key])) for key in VECTOR_INFO_ARRAY_KEYS + (ROPE_INFO_KEYS if self.setup.elastic
                                                                            else ())]
        plan += [(key, (every, sc + slot)) for key, slot in (
            ("load_error", lay.S_LOAD_ERROR), ("reward_tracking", lay.S_R_TRACK), ("reward_effort", lay.S_R_EFFORT),
            ("reward_lateral", lay.S_R_LATERAL), ("reward_slewing", lay.S_R_SLEWING), ("cost", lay.S_SLACK),
            ("constraint_lateral_force", lay.S_MAX_LATERAL))]
        keys = ("trial", "k", "slack", "action_clipped", "termination_reason") + tuple(key for key, _ in plan)
        return tuple(plan), {"_" + key: self._all_true for key in keys}

    def _info_views(self, info, k, trial, slack, clipped, reasons) -> dict:
        """The ``infos`` dict (with its ``_key`` masks) over the given buffers."""
        views = {"trial": trial, "k": k, "slack": slack, "action_clipped": clipped, "termination_reason": reasons}
        for key, index in self._info_index:
            views[key] = info[index]
        views.update(self._info_masks)
        return views

    def _outputs(self, stepped: bool = False, obs: np.ndarray | None = None,
                 info: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
        """The observations and the ``infos`` now, under the ``copy`` policy (``stepped``: after a step;
        ``obs`` and ``info``: copies the step kernel made, used under ``copy=True``)."""
        if self.copy:
            obs = self._obs.copy() if obs is None else obs
            info = self._info.copy() if info is None else info
            infos = self._info_views(info, self._k.copy(), self._trial.copy(), self._slack.copy(),
                                     self._clipped.copy(), self._reasons.copy())
        else:
            obs = self._obs
            infos = dict(self._own_views)
        std = self._obs_std if self._obs_std_env is None else self._obs_std_env
        if self._obs_noise or (self._obs_std_env is not None and np.any(std > 0)):
            obs = obs + (self.np_random.standard_normal(obs.shape) * std).astype(np.float32)
            np.clip(obs, self.setup.obs_low_f32, self.setup.obs_high_f32, out=obs)
        if self._task_obs is not None:
            start = self._k == 0  # envs at a trial's start (reset now, or on this autoreset step)
            self._task_obs.reset(start)
            if stepped:
                self._task_obs.integrate(obs, ~start)
            obs = self._task_obs(obs, self._ref, self._ref_index, np.minimum(self._k, self._trial_steps),
                                 self._trial_steps, self._nominal_mass)
        if self._nominal_mass_ratio != 1.0 or self.task_source is not None:
            infos["payload_mass"] = self._nominal_mass.copy()
        if self.task_source is not None:
            infos["task_index"] = np.array([-1 if t is None else t.index for t in self._task_tables])
            infos["_task_index"] = self._all_true
        if self.setup.elastic:
            infos["rope_slack"] = infos["rope_stretch"] <= 0.0
            infos["_rope_slack"] = self._all_true
        return obs, infos


def _reference_counts(arrays: tuple) -> list[int]:
    """Each array's reference count, in the one way :data:`_OWN_REFERENCES` was measured."""
    return [sys.getrefcount(a) for a in arrays]


#: sets of ``copy=True`` output arrays the vector env keeps for reuse (:meth:`CPMMCVectorEnv._copy_outputs`):
#: two, so that a wrapper that holds the last step's outputs while it steps still frees the set before
_SPARE_OUTPUTS = 2


def _array_forms(arrays: tuple) -> tuple:
    """What a caller that owns an array may change of it besides its values: shape, strides, dtype, writeable."""
    return tuple((a.shape, a.strides, a.dtype, a.flags.writeable) for a in arrays)


#: the count of an array held by nothing but a tuple, as :func:`_reference_counts` sees it: a log buffer
#: with more is viewed by a log (every numpy view holds a reference to the array that owns its memory)
_OWN_REFERENCES = max(_reference_counts((np.empty(1),)))


@contextmanager
def _collector_paused():
    """Python's cyclic garbage collector paused while a trial end builds its logs and metrics.

    An end of a thousand trials makes some ten thousand containers (logs, dicts, lists) at once, none of
    them in a reference cycle.  With the collector running, the collections their own allocations trigger
    find them all alive and promote them to the oldest generation, and every few ends that growth sets off
    a full collection of every object of the process, which costs more than the end itself.  Paused, they
    reach the caller in the youngest generation and are freed by reference counting when the caller drops
    them.  A collector the caller had disabled stays disabled.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


#: (N, width) ``infos`` entries of the vector env: column blocks of its info record
VECTOR_INFO_ARRAY_KEYS = (
    "q", "qdot", "load_position", "q_desired", "qdot_desired", "qddot_desired", "load_reference", "tau_applied",
    "tau_disturbance", "cable_tensions", "lateral_forces", "actuator_powers",
)
