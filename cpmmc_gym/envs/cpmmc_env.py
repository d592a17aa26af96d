"""CPMMC-v0: three mobile cranes tracking the paper's helix, one episode per trial."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium import logger

from ..metrics import batch_metrics
from ..params import CPMMCParams
from ..trajectory import CartesianPath, JointReference
from . import transition as tr
from ..status import termination_reason
from . import layouts as lay
from .layouts import (
    S_CLIPPED, S_LOAD_ERROR, S_MAX_LATERAL, S_MIN_TENSION, S_R_EFFORT, S_R_LATERAL, S_R_SLEWING, S_R_TRACK, S_REWARD,
    S_SLACK,
)

#: ``info`` entries of a state (reset and step): read-only views of the env's info record
STATE_INFO_ARRAY_KEYS = ("q", "qdot", "q_desired", "qdot_desired", "qddot_desired", "load_position", "load_reference")
#: ``info`` entries of a step: the state's, then the step's forces
INFO_ARRAY_KEYS = STATE_INFO_ARRAY_KEYS + (
    "tau_applied", "tau_disturbance", "cable_tensions", "lateral_forces", "actuator_powers",
)
#: the elastic plant's extra ``info`` entries of a step, per rope (3,): views of its rope record
#: (``rope_slack``, stretch <= 0, is computed from ``rope_stretch``)
ROPE_INFO_KEYS = ("rope_stretch", "rope_peak_tension", "rope_snaps")
from ..actuators import ActuatorDynamics, ActuatorState

if TYPE_CHECKING:
    from ..tasks import Task, TaskDistribution, TaskSuite
from .task_observation import TaskObservation
from .task_source import TaskSource, check_task_arguments, max_steps_of, task_tables
from .trial import (
    ONE_ENV, TrialLog, TrialSetup, as_action_array, build_trial_log, check_flag, deprecated_reference_property, requested_trial,
    trial_setup_arguments,
)


class CPMMCEnv(gym.Env):
    """
    ## Description

    Three mobile cranes stand on an equilateral triangle of side 20 m and hold
    one point-mass payload by three cables: the cables and the load form a
    cable parallel manipulator whose vertices, the boom tips, move with the
    cranes (a "CPMMC").  The task is the case study of Qian, Zi & Ding,
    *Dynamics and trajectory tracking control of cooperative multiple mobile
    cranes*, Nonlinear Dynamics (2015): the load follows a rising helix
    (eq. 97) while a repetitive disturbance (eq. 98) acts on the joints.  The
    plant is the paper's Lagrange model (``cpmmc_gym.CPMMCModel``), rigid
    massless cables while taut, integrated with RK4.

    **One episode is one trial** of iterative learning control: every episode
    has the same reference, the same initial state q(0) = q_d(0),
    q_dot(0) = q_d_dot(0), and (unless noise is asked for) the same
    disturbance.  ``info["trial"]`` counts the trials, ``info["k"]`` indexes
    the control step so a learning controller can index its memory.

    ## Plants

    ``cable="rigid"`` (default) is the paper's plant above.  ``cable="elastic"``
    (``docs/model.md`` s. 10) replaces each cable by a steel wire rope of
    axial rigidity ``rope_stiffness`` that stretches, goes slack and snaps
    taut again, and gives each winch a drum inertia ``winch_mass``; the load
    is a point mass whose position and velocity are state.  The action is the
    same generalized force (on the elastic plant the winch force acts on the
    drum, and l_i in q is the *unstretched* length paid out; the rope tension
    is no longer -tau_l).  ``env.unwrapped.model`` is then an
    ``ElasticCPMMCModel``: its mass matrix, Coriolis and gravity terms,
    kinematics and inverse dynamics are the rigid model's (what controllers
    use, unchanged), and it also knows the ropes (``equilibrium_state``,
    ``rope_tensions``, ``plant_step``).  The elastic plant starts at rest on
    its ropes (``equilibrium_state`` of the reference's start), integrates
    ``n_substeps`` from its fastest rope mode, and by default *costs* slack
    (``info["cost"]``) instead of ending the episode.

    ## Action Space

    ``Box(-limit, limit, (dof,), float32)``: the generalized forces, in the
    order of q: slewing torques tau_phi1..3 [N m], winch forces tau_l1..3
    [N, positive pays cable out; the cable tension is -tau_l], and with
    ``luffing="actuated"`` cylinder forces tau_lc1..3 [N].  Default limits:
    2e5 N m, 2e5 N, 2e6 N (``action_limits``).  Out-of-bound actions are
    clipped and ``info["action_clipped"]`` says so; non-finite or wrongly
    shaped actions raise ``ValueError``.  The space is physical and not
    normalised to [-1, 1], deliberately: a controller (PD, ILC) acts in
    newtons, and the limits differ by orders of magnitude between joints.
    Gymnasium's and SB3's env checkers both recommend a normalised action
    space; that recommendation is their only warning on this env.  RL agents
    should act through ``cpmmc_gym.wrappers.ResidualActionWrapper``, whose
    space is [-1, 1].

    ## Observation Space

    ``Box(low, high, (4 dof + 7,), float32)``; ``env.unwrapped.observation_structure``
    names the slices.  For the default 6-input model (dof = 6, shape 31):

    | Index  | Observation                                   | Min     | Max    | Unit       |
    |--------|-----------------------------------------------|---------|--------|------------|
    | 0-5    | joint error e = q_d - q                        | -2pi/-100 | 2pi/100 | rad, m   |
    | 6-11   | joint velocity error e_dot                     | -50     | 50     | rad/s, m/s |
    | 12-17  | q = (phi_1..3, l_1..3)                         | -2pi/0  | 2pi/100 | rad, m    |
    | 18-23  | q_dot                                          | -50     | 50     | rad/s, m/s |
    | 24-26  | load position error P_d - P                    | -50     | 50     | m          |
    | 27-29  | load velocity error                            | -100    | 100    | m/s        |
    | 30     | trial phase t / T                              | 0       | 1      | -          |

    The observation is taken *after* the step, against the reference at the
    new step index.  ``observation_noise_std`` adds seeded Gaussian noise to
    what the agent sees (``info`` keeps the true values).  Leaving the bounds
    ends the episode (``"state_out_of_bounds"``); the returned observation is
    clipped to them, so it is always in the space and finite.

    ## Info

    At every step: ``trial`` j, ``k``, ``t`` [s]; the state ``q``, ``qdot``,
    ``load_position`` and the desired ``q_desired``, ``qdot_desired``,
    ``qddot_desired``, ``load_reference`` at step k; ``load_error`` [m], the
    scalar |P_d - P| (the observation's 3-vector P_d - P is the slice
    ``observation_structure["load_position_error"]``);
    for the step just taken ``tau_applied`` (after clipping),
    ``action_clipped``, ``tau_disturbance`` (at its start),
    ``cable_tensions``, ``lateral_forces`` [N], ``actuator_powers`` [W];
    the reward terms; the safety terms ``slack``, ``cost``,
    ``constraint_tension_margin``, ``constraint_lateral_force``; and
    ``termination_reason``.  The arrays are read-only and never shared
    between two calls (they are views of the trial's own log).  ``reset``
    returns the state, the desired state, ``trial``, ``k`` and ``t``.

    On the elastic plant a step's ``info`` also holds, per rope (3,):
    ``cable_tensions`` (the rope tensions at the step's *end*, >= 0),
    ``rope_stretch`` [m] and ``rope_slack`` (stretch <= 0) at the end,
    ``rope_peak_tension`` [N] (the largest over the step's sub-step grid) and
    ``rope_snaps`` (slack -> taut events in the step); ``slack`` and ``cost``
    are 1 when a rope is slack at the end or snapped during the step (or a
    tension is below ``min_tension``), and ``lateral_forces`` are at the end.
    Its trial log adds these per step and ``quasi_static_tensions``, and
    ``trial_metrics`` adds ``slack_duration`` [s], ``snap_events``,
    ``peak_dynamic_tension`` [N], ``quasi_static_tension`` [N] and
    ``dynamic_amplification`` (per rope), with ``total_snap_events``,
    ``max_peak_dynamic_tension`` and ``max_dynamic_amplification``.  The
    quasi-static tension is the rigid plant's tension that carries the load
    along the *reference* (Newton on the load, the rigid inverse dynamics'
    -tau_l); the dynamic amplification factor is the peak tension over its
    largest value (:func:`cpmmc_gym.metrics.rope_metrics`).

    ## Rewards

    r = w_track exp(-|P - P_d| / 0.25 m) - w_effort mean((tau / limit)^2)
    - w_lateral mean(|F_lat|) / 1000 N + w_slewing exp(-|phi_d - phi| / 0.01 rad),
    defaults w = (1, 0.1, 0.1, 0).  Why: it
    ranks controllers as the paper does, load tracking first, then effort and
    the lateral (off-plane) load on the booms.  The optional slewing term
    (``reward_weights={"slewing": w}``, scale ``slewing_tracking_scale``) rewards the
    slewing angles' tracking of q_d = IK(P_d): the cranes have three degrees
    of freedom more than the load, and a controller rewarded on the load
    alone may track it with the booms slewed off their reference, which
    tilts the cables out of the boom planes (lateral force).  The tracking term is in
    [0, 1] and the effort term in [-1, 0] (the action is clipped), but the
    lateral term is unbounded below: |F_lat| has no a-priori bound.  So with
    ``terminate_on_*`` rules off, ending early never pays only as long as
    w_track r_track + w_effort r_effort + w_lateral r_lateral >= 0 on the
    steps given up, i.e. while the mean lateral force stays below
    ``lateral_scale`` (w_track r_track - w_effort) / w_lateral; a policy
    that drives larger lateral forces can earn more by ending the trial
    (the reward will be revisited, with a version bump, in ``-v1``).  The
    terms are in ``info["reward_tracking"]``, ``["reward_effort"]``,
    ``["reward_lateral"]``, ``["reward_slewing"]``.  For constrained RL, ``info["cost"]`` is 1 on a
    step with a slack cable, ``info["constraint_tension_margin"]`` the
    smallest tension minus ``min_tension`` and
    ``info["constraint_lateral_force"]`` the largest |F_lat|.

    ## Starting State

    Deterministic: q(0) = IK(P_d(0)), q_dot(0) = q_d_dot(0) (``docs/model.md`` s. 7).
    Each reset starts the next trial (``info["trial"]`` + 1); a reset with a
    ``seed`` starts a new experiment at trial 0, and ``options={"trial": j}``
    sets the index explicitly, an integer 0 <= j < 2**62.

    ## Episode End

    Truncation at t = ``duration`` (the trial is over).  Termination, with
    ``info["termination_reason"]``: ``"cable_slack"`` (a tension below
    ``min_tension`` at any RK4 stage of the step, if ``terminate_on_slack``),
    ``"infeasible_geometry"`` / ``"singular_geometry"`` (no hanging
    configuration, collinear tips, load in the tips' plane),
    ``"non_finite_state"``, ``"load_error_limit"`` (|P - P_d| above
    ``max_load_error``), ``"load_below_ground"`` (Z < 0; on the elastic plant
    from the state's P),
    ``"state_out_of_bounds"`` (the observation left its bounds).  When the
    step left the model's validity (the three geometry/finiteness reasons),
    the env rejects it and reports the last valid state, the one at the
    start of the step, so that nothing returned is NaN; the other reasons
    report the state reached.  ``info["cost"]`` and the constraint terms are
    there on every step for constrained RL.

    On the last step of a trial (termination, truncation at ``duration``,
    or truncation by a ``TimeLimit`` wrapper, e.g. ``gym.make(...,
    max_episode_steps=50)``), ``info["trial_log"]`` holds the whole trial's
    arrays (:meth:`trial_log`, a read-only mapping) and
    ``info["trial_metrics"]`` its summary, a JSON-ready dict
    (:func:`cpmmc_gym.metrics.trial_metrics`) with the keys ``steps`` (the
    number of control steps taken), ``max_joint_error`` and
    ``max_joint_velocity_error`` (dof,) [rad, m], ``max_load_error`` and
    ``rms_load_error`` [m], ``max_lateral_force`` (3,) [N],
    ``max_cable_tension`` and ``min_cable_tension`` (3,) [N],
    ``max_power`` (dof,) [W], ``energy_used`` [J] and ``slack_steps``
    (the number of control steps with a slack cable).  ``env.n_steps`` =
    ``duration / dt`` is the full trial's number of control steps K, the
    length of a learning controller's memory (k = 0..K-1).

    ``step`` before the first ``reset`` raises a RuntimeError.  Stepping
    after the end warns and does nothing (Gymnasium's usual behaviour).

    ## Arguments

    ```python
    env = gym.make("CPMMC-v0", payload_mass=3000.0, luffing="fixed")
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `payload_mass` | float | None (3000.0) | load mass m [kg]; None: `params.payload_mass` |
    | `luffing` | str | None (`"fixed"`) | `"fixed"` (6 inputs, the paper's case) or `"actuated"` (9 inputs); None: `params.luffing` |
    | `duration` | float | 4.0 | trial length T [s] (one helix revolution); the paper gives none |
    | `dt` | float | 0.01 | control step [s] |
    | `n_substeps` | int | None (1 rigid; elastic: from the rope's fastest mode) | RK4 steps per control step; None: 1 on the rigid plant (within nanometres of 16; `tests/test_env_accuracy.py`), on the elastic plant ceil(dt omega_max / 0.15) with omega_max the fastest rope mode along the reference (`docs/model.md` s. 10.7; 4 at the defaults) |
    | `disturbance` | str or callable | `"paper"` | `"paper"` (eq. 98), `"none"`, or `f(t: (K,)) -> (K, dof)` |
    | `disturbance_noise_std` | float or array | 0.0 | seeded non-repetitive noise on top [N m, N] |
    | `reference` | CartesianPath | None (helix, eq. 97) | desired load path (`cpmmc_gym.trajectory`); kept as `env.reference_path`, its image on the control grid is `env.joint_reference` |
    | `reward_weights` | dict | None (`{"tracking": 1, "effort": 0.1, "lateral": 0.1, "slewing": 0}`) | reward weights; missing keys keep their default |
    | `tracking_scale` | float | 0.25 | length scale of the tracking term [m] |
    | `lateral_scale` | float | 1000.0 | force scale of the lateral term [N] |
    | `slewing_tracking_scale` | float | 0.01 | angle scale of the slewing-tracking term [rad] |
    | `min_tension` | float | 0.0 | slack threshold [N] |
    | `terminate_on_slack` | bool | None (True rigid, False elastic) | end the episode on slack (else count it in the log and in `info["cost"]`); None: True on the rigid plant, whose cables are valid only while taut, False on the elastic plant, where slack is physics |
    | `max_load_error` | float | 2.0 | termination bound on |P - P_d| [m] |
    | `observation_noise_std` | float or array | 0.0 | seeded Gaussian noise on the observation (scalar or per entry) |
    | `action_limits` | dict or array | None (see above) | keys `slewing`, `winch`, `cylinder` |
    | `params` | CPMMCParams | None (Table 1) | full parameter set; `payload_mass` and `luffing`, when given, override its two fields |
    | `nominal_params` | CPMMCParams | None | the nominal model controllers get as `env.unwrapped.model` (model error); the plant integrates `params`; may differ only in `payload_mass`, `boom_mass`, `turret_inertia`; None: the plant's own |
    | `record_log` | bool | True | keep the trial log (off: faster, no `trial_log`) |
    | `render_mode` | str | None | `"human"` or `"rgb_array"` |
    | `cable` | str | None (`"rigid"`) | the plant: `"rigid"` (the paper's inextensible cables) or `"elastic"` (ropes that stretch, go slack and snap taut, `docs/model.md` s. 10); None: `params.cable` |
    | `rope_stiffness` | float | None (1.8e7) | elastic only: axial rigidity EA of each rope [N]; None: `params.rope_stiffness` (a 20 mm 6x36 IWRC rope); with the rigid plant it raises |
    | `rope_damping` | float | None (0.02) | elastic only: damping ratio of each rope's axial mode (>= 0); None: `params.rope_damping`; with the rigid plant it raises |
    | `winch_mass` | float | None (1000.0) | elastic only: reflected inertia of each winch at the rope [kg]; None: `params.winch_mass`; with the rigid plant it raises |
    | `actuator_dynamics` | ActuatorDynamics | None | friction of the slewing bearings and winches and first-order lags of the drives (`cpmmc_gym.actuators`, `docs/model.md` s. 13), between the (clipped) action and the joints; unknown to `model`; `info["tau_applied"]` is then the force reaching the joints; None: ideal actuators (the paper's) |
    | `task` | Task, TaskSuite, TaskDistribution or str | None | a task per trial (`docs/model.md` s. 12.6): one `cpmmc_gym.tasks.Task`, a suite (`"validation"`, `"test"`, `"paper"`, a `.json` file; taken in order, `options={"task": i}` picks one) or a distribution (`"train"`: sampled from `np_random` at every reset, every sample feasible). The task sets the path, duration, nominal and true load, disturbance and its seeded noise, observation noise and model error, so `payload_mass`, `duration`, `disturbance`, `disturbance_noise_std`, `reference`, `observation_noise_std`, `nominal_params` and `actuator_dynamics` must keep their defaults. `info` at reset and the trial log hold `task` (its dict) and `task_index`; `env.n_steps`, `joint_reference`, `reference_path`, `true_params` and `task` follow the current trial |
    | `reference_preview` | tuple of int | None | append to the observation, per horizon h [control steps], q_d(k+h) - q_d(k), q_d_dot(k+h), q_d_ddot(k+h), then the nominal load [t] (`observation_structure` names the slices; `docs/model.md` s. 12.6); None: the plain observation. `CPMMCTasks-v0` sets (0, 10, 25) |

    ## Tasks

    ``gym.make("CPMMCTasks-v0")`` is this env with ``task="train"`` and
    ``reference_preview=(0, 10, 25)``: a task of the training distribution
    per trial, with model error (the plant's load, boom and turret differ
    from the nominal ``model``; friction and actuator lag act), and the
    preview observation.  ``gym.make("CPMMCTasks-v0", task="test")`` runs
    the frozen test suite in order.  ``CPMMC-v0`` keeps the paper's trial.

    ## Version History

    * v0: initial release.  (Added without a change of the default: the
      opt-in elastic plant, ``cable="elastic"``; ``n_substeps`` and
      ``terminate_on_slack`` default to None, meaning 1 and True on the
      rigid plant as before.)  (Attribute renames without a change of numbers:
      the observation slice ``load_error`` is now ``load_position_error``;
      ``env.reference``, a JointReference, is now ``env.joint_reference``,
      the old name a deprecated alias.)  (Opt-in, without a change of the
      default: ``actuator_dynamics``, ``task`` and ``reference_preview``;
      ``CPMMCTasks-v0`` registered.)
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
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
        record_log: bool = True,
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
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.record_log = check_flag("record_log", record_log)
        self.setup = TrialSetup(**trial_setup_arguments(locals()))
        s = self.setup
        self.model = s.model
        #: the desired load path (the ``reference`` argument, or the default helix)
        self.reference_path: CartesianPath = s.reference
        #: the path on the control grid t_k, k = 0..K, with its joint-space image q_d = IK(P_d)
        self.joint_reference: JointReference = s.joint_reference
        self.dof = d = self.model.dof
        self.dt = s.dt
        #: K, the number of control steps of a full trial
        self.n_steps = s.n_steps
        self.action_space = spaces.Box(-s.action_limit.astype(np.float32), s.action_limit.astype(np.float32), dtype=np.float32)
        self.observation_space = spaces.Box(s.obs_low_f32, s.obs_high_f32, dtype=np.float32)
        self.observation_structure = dict(s.layout)
        self._p = s.params.vector()  # the plant's true parameters; self.model is the nominal model
        self._actuated = self.model.params.luffing == "actuated"
        self._mass = float(s.params.payload_mass)  # the plant's load
        self._nominal_mass = float(self.model.payload_mass)  # the load controllers are told (info, log)
        self._n_obs = s.n_obs
        self._state = np.array(s.initial_state)  # rows q, q_dot (elastic: then P, P_dot); updated in place by the kernel
        self._min_tension = s.min_tension
        self._dist = s.disturbance_table
        self._obs_noise = bool(np.any(s.observation_noise_std > 0))
        self._action_shape = (d,)
        # the trial log, preallocated once (a trial's log is copied out of it at the trial's end)
        K = self.n_steps if self.record_log else 0
        # tasks (docs/model.md s. 12.6): a source of tasks, one per trial; buffers sized to its longest trial
        self.task_source = TaskSource(task, s.params) if task is not None else None
        self._task_tables = None
        self._task_count = 0
        self._times = s.times_ro
        if self.task_source is not None:
            self._max_steps = max_steps_of(self.task_source, s.dt)
            K = self._max_steps if self.record_log else 0
            self._times = np.arange(self._max_steps + 1) * s.dt
            self._times.flags.writeable = False
        self._obs_std = np.asarray(s.observation_noise_std, dtype=np.float64)
        # friction and actuator lag of the plant (s. 13), unknown to the nominal model
        self._actuators = ActuatorState(d, 1, s.dt)
        if actuator_dynamics is not None:
            self._actuators.configure(0, actuator_dynamics)
        # the reference preview and nominal load appended to the observation (task envs, s. 12.6)
        if reference_preview is not None:
            self._task_obs = TaskObservation(d, reference_preview, s.obs_low_f32, s.obs_high_f32, 1, s.dt)
            self.observation_space = spaces.Box(self._task_obs.low, self._task_obs.high, dtype=np.float32)
            self.observation_structure = dict(self._task_obs.layout)
        else:
            self._task_obs = None
        # a batch of one env, time major as the vector env's (step, env, column)
        self._log_state = np.empty((K + 1, 1, lay.width(s.state_layout)))
        self._log64 = np.empty((max(K, 1), 1, lay.width(s.log_step64_layout)))
        self._log32 = np.empty((max(K, 1), 1, lay.width(s.log_step32_layout)), dtype=np.float32)
        # the kernel's arguments but the state, action, step, disturbance and outputs, bound once
        # writable copies, typed like the vector env's per-thread copies: read-only arrays would make numba
        # compile a second specialization of the whole step kernel tree (cold compile time)
        self._kernel_constants = (
            np.array(s.ref_table), self._mass, np.array(self._p), self._actuated, s.settings, s.action_limit,
            s.obs_low, s.obs_high,
        )
        self._log_args = (self._log_state, self._log64, self._log32, self.record_log, s.rope)
        # info entries: slices of the info record (layouts.info_record_layout), bound once
        il = s.info_layout
        self._w_info = lay.width(il)
        self._info_arrays = tuple((key, il[key]) for key in INFO_ARRAY_KEYS + (ROPE_INFO_KEYS if s.elastic else ()))
        self._stretch = il["rope_stretch"] if s.elastic else None
        self._state_arrays = tuple((key, il[key]) for key in STATE_INFO_ARRAY_KEYS)
        self._sc = il["scalars"]
        self._t_slot = il["t"].start
        self._log_limit = self.n_steps  # the step that ends the trial, TimeLimit included (set at reset)
        self._trial = -1
        self._k = 0
        self._done = True
        self._was_reset = False
        self._termination_reason = None
        self._last_obs = s.initial_observation.copy()
        self._row = s.initial_info_record  # latest info record (read-only)
        self._renderer = None

    # ------------------------------------------------------------------ API
    reference = deprecated_reference_property

    @property
    def trial(self) -> int:
        """Index j of the current trial (0 after the first reset)."""
        return self._trial

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        j = requested_trial(options, seed, allowed=("trial", "task") if self.task_source is not None else ("trial",))
        self._trial = self._trial + 1 if j is None else j
        s = self.setup
        self._k = 0
        self._done = False
        self._was_reset = True
        self._termination_reason = None
        self._actuators.reset(0)
        if self.task_source is not None:
            plain_obs, row = self._start_task(seed, options)
        else:
            self._dist = s.disturbance_for_trial(self.np_random)
            self._state[:] = s.initial_state
            if self.record_log:
                self._log_state[0, 0] = s.initial_state_record
            row = s.initial_info_record.copy()
            plain_obs = s.initial_observation.copy()
        limit = _time_limit_of(self)
        self._log_limit = self.n_steps if limit is None else min(limit, self.n_steps)
        self._row = row
        row.flags.writeable = False
        info = {"trial": self._trial, "t": 0.0, "k": 0, "payload_mass": self._nominal_mass}
        for key, sl in self._state_arrays:
            info[key] = row[sl]
        info["load_error"] = float(row[self._sc][S_LOAD_ERROR])
        info["termination_reason"] = None
        if self._task_tables is not None:
            info["task"] = self._task_tables.task.to_dict()
            info["task_index"] = self._task_tables.index
        self._last_obs = self._observation(plain_obs, 0)
        if self.render_mode == "human":
            self.render()
        return self._last_obs, info

    def step(self, action):
        a = action
        # the kernel sees float64 only: a float32 action would compile a second specialization of the whole
        # step kernel tree (tens of seconds cold); converting 6 numbers costs well under a microsecond
        if not (
            type(a) is np.ndarray and a.shape == self._action_shape and a.dtype.char in "fd" and a.flags.c_contiguous
        ):
            a = as_action_array(action, self._action_shape)
        elif a.dtype.char == "f":
            a = a.astype(np.float64)
        if self._done:
            if not self._was_reset:
                raise RuntimeError("CPMMCEnv.step() called before reset(): call reset() first")
            as_action_array(action, self._action_shape)  # bad actions are rejected even here
            logger.warn(
                "You are calling 'step()' even though this environment has already returned terminated = True "
                "or truncated = True. Call 'reset()' first; this step does nothing."
            )
            return self._last_obs.copy(), 0.0, self._termination_reason is not None, self._termination_reason is None, {
                "termination_reason": self._termination_reason
            }
        k = self._k
        if self._actuators.active:  # friction and lag act between the command and the joints (s. 13)
            limit = self._kernel_constants[5]
            a = self._actuators.apply(np.clip(a, -limit, limit)[None], self._state[1:2, : self.dof])[0]
        row = np.empty(self._w_info)
        obs = np.empty(self._n_obs, dtype=np.float32)
        code = tr.env_step_kernel(self._state, a, k, self._dist, *self._kernel_constants, obs, row, 0.0,
                                  *self._log_args)
        if code < 0:
            raise ValueError(f"action must be finite [N m, N]; got {np.asarray(action).tolist()}")
        row.flags.writeable = False
        self._row = row
        kk = k + 1
        if self._obs_noise or self._task_obs is not None:
            obs = self._observation(obs, kk)
        self._last_obs = obs
        self._k = kk
        sc = row[self._sc].tolist()
        terminated = code != 0
        truncated = (not terminated) and kk >= self.n_steps
        info = {"trial": self._trial, "t": row[self._t_slot].item(), "k": kk, "payload_mass": self._nominal_mass}
        for key, sl in self._info_arrays:
            info[key] = row[sl]
        info["load_error"] = sc[S_LOAD_ERROR]
        info["action_clipped"] = sc[S_CLIPPED] > 0.0
        info["reward_tracking"] = sc[S_R_TRACK]
        info["reward_effort"] = sc[S_R_EFFORT]
        info["reward_lateral"] = sc[S_R_LATERAL]
        info["reward_slewing"] = sc[S_R_SLEWING]
        info["slack"] = sc[S_SLACK] > 0.0
        info["cost"] = sc[S_SLACK]
        info["constraint_tension_margin"] = sc[S_MIN_TENSION] - self._min_tension
        info["constraint_lateral_force"] = sc[S_MAX_LATERAL]
        if self._stretch is not None:
            info["rope_slack"] = row[self._stretch] <= 0.0
        info["termination_reason"] = None
        if terminated or truncated:
            self._done = True
            self._termination_reason = termination_reason(code)
            info["termination_reason"] = self._termination_reason
        # the trial's last step: its end, or the step a wrapping TimeLimit truncates
        if (terminated or truncated or kk == self._log_limit) and self.record_log:
            info["trial_log"] = self.trial_log()
            info["trial_metrics"] = self._trial_metrics()
        if self.render_mode == "human":
            self.render()
        return obs, sc[S_REWARD], terminated, truncated, info

    def trial_log(self) -> TrialLog:
        """Copies of the current trial's log arrays, up to the last step taken, as a read-only mapping.

        Keys: ``t`` (K+1,) [s]; ``q``, ``qdot``, ``q_desired``, ``qdot_desired``
        (K+1, dof); ``load_position``, ``load_reference`` (K+1, 3) [m];
        ``tau`` (applied, after clipping), ``tau_disturbance``,
        ``actuator_powers`` (K, dof); ``cable_tensions``, ``lateral_forces``
        (K, 3) [N]; ``slack`` (K,) bool; ``reward`` (K,); and
        ``termination_reason``, ``trial``, ``payload_mass``.  Row k of the
        step arrays is the step from t_k to t_{k+1}.  After an invalid-state
        termination the last state row is the last valid state.  A
        :class:`~cpmmc_gym.envs.trial.TrialLog` (a Mapping, not a dict, so
        that Gymnasium's vector envs carry it whole); ``dict(log)`` copies it.
        """
        if not self.record_log:
            raise RuntimeError("trial_log() needs record_log=True")
        if not self._was_reset:
            raise RuntimeError("trial_log() needs a reset() first")
        tables = self._task_tables
        return build_trial_log(
            self.setup, self._log_state[:, 0], self._log64[:, 0], self._log32[:, 0], self._k, self._termination_reason, self._trial,
            self._nominal_mass, plant_mass=self._mass, ref_table=None if tables is None else tables.ref_table,
            times=self._times, extra=None if tables is None else {"task": tables.task.to_dict(),
                                                                 "task_index": tables.index},
        )

    def _trial_metrics(self) -> dict:
        """The current trial's :func:`cpmmc_gym.metrics.trial_metrics`, by the metrics core on the env's own
        buffers (a batch of one, as the vector env's)."""
        k = np.array([self._k])
        ref = self._kernel_constants[0]  # the trial's writable table: one compiled specialization with the vector env's
        return batch_metrics(self.setup.log_columns, self.dt, ONE_ENV, k + 1, k, self._log_state, self._log64,
                             self._log32, ref[None], ONE_ENV, np.array([self._mass], dtype=float))[0]

    @property
    def true_params(self) -> CPMMCParams:
        """The plant's true parameters, for analysis only (controllers get :attr:`model`, the nominal model).

        With ``task=``, those of the current trial's task."""
        if self._task_tables is not None:
            return self._task_tables.task.true_params(self.setup.params)
        return self.setup.params

    @property
    def task(self):
        """The current trial's :class:`~cpmmc_gym.tasks.Task` (None without ``task=``)."""
        return None if self._task_tables is None else self._task_tables.task

    # ------------------------------------------------------------ internals
    def _start_task(self, seed, options):
        """Pick the trial's task, install its tables and start its initial state; returns (obs, info record)."""
        src = self.task_source
        if seed is not None:
            self._task_count = 0
        requested = None
        if options and "task" in options:
            requested = src.check_requested(options["task"])
        task, index = src.pick(self.np_random, 0, self._task_count, 1, requested)
        self._task_count += 1
        t = task_tables(self.setup, task, max(self._trial, 0), index, self._max_steps)
        self._task_tables = t
        self.n_steps = t.n_steps
        self.joint_reference = t.joint_reference
        self.reference_path = t.path
        self._mass = t.plant_mass
        self._nominal_mass = t.nominal_mass
        self._p = t.plant_vector
        self._dist = t.dist_table
        self._obs_std = np.asarray(t.observation_noise_std)
        self._obs_noise = t.observation_noise_std > 0
        self._actuators.configure(0, t.actuators)
        self._actuators.reset(0)
        c = self._kernel_constants
        self._kernel_constants = (t.ref_table, t.plant_mass, t.plant_vector) + c[3:]
        self._log_args = self._log_args[:4] + (t.rope,)
        obs = np.empty(self._n_obs, dtype=np.float32)
        row = np.empty(self._w_info)
        st = tr.env_reset_kernel(self._state, t.ref_table, t.plant_mass, t.plant_vector, self._actuated,
                                 self.setup.settings, obs, self.setup.obs_low, self.setup.obs_high, row,
                                 self._log_state, self.record_log,
                                 t.rope)
        if st != 0:
            raise ValueError(f"the task's initial state is not a valid configuration (status {st})")
        return obs, row

    def _observation(self, obs: np.ndarray, k: int) -> np.ndarray:
        """``obs`` plus the seeded observation noise (in place, within the bounds), then the task entries."""
        if self._obs_noise:
            std = self._obs_std
            obs += (self.np_random.standard_normal(obs.shape) * std).astype(np.float32)
            np.clip(obs, self.setup.obs_low_f32, self.setup.obs_high_f32, out=obs)
        if self._task_obs is not None:
            if k == 0:
                self._task_obs.reset(0)
            else:
                self._task_obs.integrate(obs)
            ref = self._kernel_constants[0]
            obs = self._task_obs(obs, ref[None], 0, min(k, self.n_steps), self.n_steps, self._nominal_mass)
        return obs

    # --------------------------------------------------------------- render
    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'You can specify the render_mode at initialization, e.g. gym.make("CPMMC-v0", render_mode="rgb_array")'
            )
            return None
        if self._renderer is None:
            from .render import CPMMCRenderer

            self._renderer = CPMMCRenderer(self.model, self.joint_reference, self.render_mode)
        P = np.asarray(self._row[self.setup.info_layout["load_position"]])
        return self._renderer.draw(self._state[0, : self.dof].copy(), P, self._k * self.dt)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _time_limit_of(env: CPMMCEnv) -> int | None:
    """``max_episode_steps`` of a ``TimeLimit`` wrapping ``env``, found from inside ``env.reset``.

    ``gym.make(..., max_episode_steps=n)`` gives the unwrapped env a spec
    with ``max_episode_steps=None`` and truncates in the wrapper, so the env
    cannot know from its own state that a step is the last; it finds the
    wrapper among the callers of its ``reset`` (TimeLimit.reset calls it
    through the wrapper chain).  Called once per reset; None without one.
    """
    frame = sys._getframe(2)
    for _ in range(32):
        if frame is None:
            return None
        owner = frame.f_locals.get("self")
        if isinstance(owner, gym.wrappers.TimeLimit) and owner.unwrapped is env:
            return int(owner._max_episode_steps)
        frame = frame.f_back
    return None
