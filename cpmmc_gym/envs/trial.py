"""Everything that defines one trial, shared by the single and the vector env.

:class:`TrialSetup` validates the env's keyword arguments and builds the
model, the reference on the control grid, the repetitive disturbance table,
the action limits, the observation bounds and the reward settings.  Also
here, shared by both envs: the input checks (:func:`as_action_array`,
:func:`check_flag`, :func:`requested_trial`) and the trial log
(:class:`TrialLog`, :func:`build_trial_log`).
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

from ..metrics import log_columns
from ..disturbances import NoDisturbance, PaperDisturbance, SmoothNoise, sample_on_grid
from ..model import CPMMCModel
from ..params import CABLE_MODELS, ELASTIC_DEFAULTS, CPMMCParams
from ..status import termination_reason
from ..trajectory import CartesianPath, HelixPath, JointReference
from . import layouts as lay
from . import transition as tr

#: Default actuator limits: slewing torque [N m], winch force [N], cylinder force [N].
#: Chosen (the paper gives none) an order of magnitude above the largest
#: efforts of the paper's figures and of our 10 t runs (slewing ~1e4 N m with
#: plant-scaled gains, cable ~4e4 N static for 10 t, cylinders ~3e5 N).
DEFAULT_ACTION_LIMITS = {"slewing": 2.0e5, "winch": 2.0e5, "cylinder": 2.0e6}

DEFAULT_REWARD_WEIGHTS = {"tracking": 1.0, "effort": 0.1, "lateral": 0.1, "slewing": 0.0}

#: Trial indices j are integers with 0 <= j < MAX_TRIAL (both envs; int64 with room to count on).
MAX_TRIAL = 2**62


def requested_trial(options: dict | None, seed: int | None, allowed: tuple[str, ...] = ("trial",)) -> int | None:
    """The trial index a ``reset`` asks for, shared by the single and the vector env.

    ``options={"trial": j}`` sets it explicitly (0 <= j < :data:`MAX_TRIAL`);
    a seeded reset starts a new, reproducible experiment at trial 0;
    otherwise None (the next trial).  ``allowed`` lists the option keys the
    env accepts (the task envs also take ``"task"``, checked by them).
    """
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict such as {{'trial': 3}}, or None; got {options!r}")
    unknown = set(options) - set(allowed)
    if unknown:
        raise ValueError(f"reset options must be among {list(allowed)}, got {sorted(map(repr, unknown))}")
    if "trial" in options:
        j = options["trial"]
        if not (is_integer(j) and 0 <= j < MAX_TRIAL):
            raise ValueError(f"options['trial'] must be an integer in [0, 2**62), got {j!r}")
        return int(j)
    return 0 if seed is not None else None


def is_flag(value) -> bool:
    """A real boolean (Python or numpy), not merely truthy."""
    return isinstance(value, (bool, np.bool_))


def check_flag(name: str, value) -> bool:
    """``value`` as a bool; a ValueError naming ``name`` unless it is a real boolean."""
    if not is_flag(value):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def is_integer(value) -> bool:
    """An integer (Python or numpy), not a bool."""
    return isinstance(value, numbers.Integral) and not is_flag(value)


def is_real(value) -> bool:
    """A real number (Python or numpy, integer or float), not a bool."""
    return isinstance(value, numbers.Real) and not is_flag(value)


class TrialLog(Mapping):
    """A trial's log: a read-only mapping of names to arrays (and a few scalars).

    Not a ``dict`` on purpose: Gymnasium's vector envs (``SyncVectorEnv``,
    ``AsyncVectorEnv``) merge dict-valued ``info`` entries key by key into
    stacked arrays, which fails for trials of different lengths; any other
    object travels whole, in an object array.  ``dict(log)`` gives a dict.

    The per-step arrays are views of the rows copied for the envs that ended
    at the same step (or, when all of a vector env's envs ended together, of
    the log buffers it gave them), made on first access (``_rows``): a vector env ending
    a thousand trials at once would otherwise spend most of its end-of-trial
    time making views nobody reads.  Pickling sends the values, not the rows.
    """

    __slots__ = ("_data", "_rows", "_n")

    def __init__(self, data: dict, rows: dict | None = None, n: int = 0):
        # data: every key in the log's order; a key of ``rows`` holds _FROM_ROWS until first read
        self._data = data
        self._rows = rows
        self._n = n

    def __getitem__(self, key):
        value = self._data[key]
        if value is _FROM_ROWS:
            block, column = self._rows[key]
            value = block[self._n] if column is None else block[self._n, :, column]
            self._data[key] = value
        return value

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Mapping):
            return NotImplemented
        if set(self) != set(other):
            return False
        for key in self._data:
            a, b = self[key], other[key]
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                a, b = np.asarray(a), np.asarray(b)
                if not np.array_equal(a, b, equal_nan=a.dtype.kind == "f" and b.dtype.kind == "f"):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None

    def __repr__(self) -> str:
        return f"TrialLog(trial={self._data.get('trial')}, steps={len(self.get('reward', ()))}, keys={list(self._data)})"

    def __reduce__(self):
        return (TrialLog, ({key: self[key] for key in self._data},))


#: the placeholder of a :class:`TrialLog` entry still in its rows
_FROM_ROWS = object()


#: Parameters in which the nominal model may differ from the plant (model error, issue 9): the
#: dynamic ones.  The geometry must agree, so that the reference q_d = IK(P_d) is the plant's.
MODEL_ERROR_FIELDS = ("payload_mass", "boom_mass", "turret_inertia")


def nominal_model_params(nominal: CPMMCParams | None, true: CPMMCParams) -> CPMMCParams:
    """The nominal parameters controllers get: ``nominal`` (checked against the plant's ``true``), or ``true``.

    Only :data:`MODEL_ERROR_FIELDS` may differ; any other differing field raises
    ``ValueError`` naming it.
    """
    if nominal is None:
        return true
    if not isinstance(nominal, CPMMCParams):
        raise ValueError(f"nominal_params must be a CPMMCParams or None, got {type(nominal).__name__}")
    for f in fields(CPMMCParams):
        if not f.init or f.name in MODEL_ERROR_FIELDS:
            continue
        a, b = getattr(nominal, f.name), getattr(true, f.name)
        if a != b:
            raise ValueError(
                f"nominal_params.{f.name} = {a!r} differs from the plant's {b!r}: the nominal model may differ only in "
                f"{list(MODEL_ERROR_FIELDS)} (the geometry must match the plant's)")
    return nominal


def _positive(name, value, upper=math.inf):
    if not (is_real(value) and math.isfinite(value) and 0 < value < upper):
        raise ValueError(f"{name} must be a finite number in (0, {upper}), got {value!r}")
    return float(value)


def as_action_array(action, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """A validated float64, C-contiguous copy of an action (or a batch of actions).

    Rejects, with a ValueError naming ``name``: strings, masked arrays,
    arrays of non-real dtype (complex, object, strings, bools), a wrong shape
    and non-finite entries.
    """
    what = f"{name} must be a real numeric array of shape {shape} [N m, N]"
    if isinstance(action, (str, bytes, np.ma.MaskedArray)):
        raise ValueError(f"{what}, got {type(action).__name__} {action!r}")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what}, got {action!r}") from exc
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{what}, got dtype {raw.dtype} ({action!r})")
    if raw.shape != shape:
        raise ValueError(f"{name} must have shape {shape} [N m, N], got {raw.shape}")
    tau = np.ascontiguousarray(raw, dtype=np.float64)
    if not np.isfinite(tau).all():
        if tau.ndim == 2:
            bad = np.flatnonzero(~np.isfinite(tau).all(axis=1))
            raise ValueError(f"{name} must be finite [N m, N]; not finite in env(s) {bad.tolist()}")
        raise ValueError(f"{name} must be finite [N m, N]; got {tau.tolist()}")
    return tau


@dataclass
class TrialSetup:
    """Validated description of one repeated trial (see :class:`CPMMCEnv` for the arguments)."""

    payload_mass: float | None = None
    luffing: str | None = None
    duration: float = 4.0
    dt: float = 0.01
    n_substeps: int | None = None
    disturbance: str | Callable = "paper"
    disturbance_noise_std: float | np.ndarray = 0.0
    reference: CartesianPath | None = None
    reward_weights: dict | None = None
    tracking_scale: float = 0.25
    lateral_scale: float = 1000.0
    slewing_tracking_scale: float = 0.01
    min_tension: float = 0.0
    terminate_on_slack: bool | None = None
    max_load_error: float = 2.0
    observation_noise_std: float = 0.0
    action_limits: dict | np.ndarray | None = None
    params: CPMMCParams | None = None
    nominal_params: CPMMCParams | None = None
    cable: str | None = None
    rope_stiffness: float | None = None
    rope_damping: float | None = None
    winch_mass: float | None = None
    model: CPMMCModel = field(init=False)

    def __post_init__(self):
        # payload_mass and luffing default to params' values (Table 1: 3 t, fixed) ...
        if self.params is None:
            self.params = CPMMCParams()
        elif not isinstance(self.params, CPMMCParams):
            raise ValueError(f"params must be a CPMMCParams, got {type(self.params).__name__}")
        # ... and, when given, must agree with params if both are set.
        changes = {}
        if self.payload_mass is not None:
            _positive("payload_mass", self.payload_mass)
            changes["payload_mass"] = float(self.payload_mass)
        if self.luffing is not None:
            changes["luffing"] = self.luffing
        # the plant, chosen by name (docs/model.md s. 10): cable and the elastic-only fields override params';
        # CPMMCParams validates them (an unknown cable lists the known ones, an elastic field with a rigid
        # cable raises naming it)
        if self.cable is not None:
            if not isinstance(self.cable, str):
                raise ValueError(f"cable must be one of {list(CABLE_MODELS)} or None, got {self.cable!r}")
            changes["cable"] = self.cable
        for name in ELASTIC_DEFAULTS:
            value = getattr(self, name)
            if value is not None:
                if not is_real(value):
                    raise ValueError(f"{name} must be a finite number or None, got {value!r}")
                changes[name] = float(value)
        if changes:
            self.params = self.params.replace(**changes)
        self.payload_mass = self.params.payload_mass
        self.luffing = self.params.luffing
        self.cable = self.params.cable
        for name in ELASTIC_DEFAULTS:
            setattr(self, name, getattr(self.params, name))
        #: whether the plant is the elastic one (docs/model.md s. 10)
        self.elastic = self.params.elastic
        #: what the env kernels get as ``rope``: None (rigid plant) or the rope vector (elastic)
        self.rope = self.params.rope_vector() if self.elastic else None
        self.nominal_params = nominal_model_params(self.nominal_params, self.params)
        # Controllers see the nominal model only; the plant integrates the true ``params``.  On the elastic
        # plant the nominal model is an ElasticCPMMCModel: its M, C, G, kinematics and inverse dynamics are the
        # rigid model's (what the controllers use), and it also knows the ropes (equilibrium, rope modes).
        self.model = CPMMCModel(self.nominal_params)
        #: the plant's own model (true parameters), for analysis: sub-steps, rope modes, equilibrium
        self.plant_model = self.model if self.nominal_params is self.params else CPMMCModel(self.params)
        dof = self.model.dof
        self.duration = _positive("duration", self.duration, 3600.0)
        self.dt = _positive("dt", self.dt, 1.0)
        if self.n_substeps is not None and not (is_integer(self.n_substeps) and 1 <= self.n_substeps <= 1000):
            raise ValueError(f"n_substeps must be an integer in [1, 1000] or None, got {self.n_substeps!r}")
        self.n_steps = int(round(self.duration / self.dt))
        if self.n_steps < 1 or abs(self.n_steps * self.dt - self.duration) > 1e-9 * self.duration:
            raise ValueError(f"duration ({self.duration}) must be a whole multiple of dt ({self.dt})")
        self.tracking_scale = _positive("tracking_scale", self.tracking_scale)
        self.lateral_scale = _positive("lateral_scale", self.lateral_scale)
        self.slewing_tracking_scale = _positive("slewing_tracking_scale", self.slewing_tracking_scale)
        self.max_load_error = _positive("max_load_error", self.max_load_error)
        if not (is_real(self.min_tension) and math.isfinite(self.min_tension)):
            raise ValueError(f"min_tension must be a finite number [N], got {self.min_tension!r}")
        self.min_tension = float(self.min_tension)
        if self.terminate_on_slack is None:  # slack is costed, not terminated, on the elastic plant (issue 10)
            self.terminate_on_slack = not self.elastic
        self.terminate_on_slack = check_flag("terminate_on_slack", self.terminate_on_slack)
        n_obs = lay.observation_size(dof)
        try:
            obs_std = np.asarray(self.observation_noise_std, dtype=float)
        except (TypeError, ValueError):
            obs_std = np.array([np.nan])
        if obs_std.ndim > 1 or obs_std.size not in (1, n_obs) or not (np.isfinite(obs_std).all() and (obs_std >= 0).all()):
            raise ValueError(
                f"observation_noise_std must be a finite scalar or a ({n_obs},) vector >= 0, "
                f"got {self.observation_noise_std!r}"
            )
        self.observation_noise_std = obs_std.reshape(-1) if obs_std.ndim else obs_std
        # reward
        w = dict(DEFAULT_REWARD_WEIGHTS)
        if self.reward_weights is not None:
            if not isinstance(self.reward_weights, Mapping):
                raise ValueError(
                    f"reward_weights must be a dict with keys among {sorted(w)}, e.g. {w}; "
                    f"got {type(self.reward_weights).__name__} {self.reward_weights!r}"
                )
            unknown = set(self.reward_weights) - set(w)
            if unknown:
                raise ValueError(f"reward_weights keys must be among {sorted(w)}, got {sorted(unknown)}")
            w.update(self.reward_weights)
        for k, v in w.items():
            if not (is_real(v) and math.isfinite(v) and v >= 0):
                raise ValueError(f"reward_weights[{k!r}] must be a finite number >= 0, got {v!r}")
        self.reward_weights = w = {k: float(v) for k, v in w.items()}
        # actuator limits
        if self.action_limits is None or isinstance(self.action_limits, dict):
            lim = dict(DEFAULT_ACTION_LIMITS)
            if self.action_limits:
                unknown = set(self.action_limits) - set(lim)
                if unknown:
                    raise ValueError(f"action_limits keys must be among {sorted(lim)}, got {sorted(unknown)}")
                lim.update(self.action_limits)
            vec = np.array([lim["slewing"]] * 3 + [lim["winch"]] * 3 + ([lim["cylinder"]] * 3 if dof == 9 else []))
        else:
            vec = np.asarray(self.action_limits, dtype=float).reshape(-1)
            if vec.shape != (dof,):
                raise ValueError(f"action_limits must be a dict or an array of shape ({dof},)")
        if not (np.isfinite(vec).all() and (vec > 0).all()):
            raise ValueError("action_limits must be finite and > 0 [N m, N]")
        self.action_limit = vec.astype(np.float64)
        # reference on the grid t_k = k dt, k = 0..K
        path = self.reference if self.reference is not None else HelixPath()
        self.reference = path
        self.times = np.arange(self.n_steps + 1) * self.dt
        self.times_ro = self.times.view()
        self.times_ro.flags.writeable = False
        self.joint_reference = JointReference.from_path(self.model, path, self.times)
        self.phase = np.ascontiguousarray(self.times / self.duration)
        self.ref_table = reference_table(self.model, self.joint_reference, self.phase)
        self.ref_table.setflags(write=False)
        self.ref_layout = lay.reference_layout(dof)
        # RK4 sub-steps: 1 on the rigid plant (within nanometres of 16, tests/test_env_accuracy.py); on the
        # elastic plant the rule of docs/model.md s. 10.7 over the reference's states (its fastest rope mode)
        if self.n_substeps is None:
            self.n_substeps = self.plant_substeps(self.params.payload_mass) if self.elastic else 1
        # repetitive disturbance, sampled once on the RK4 stage grid
        if isinstance(self.disturbance, str):
            if self.disturbance == "paper":
                d = PaperDisturbance(dof=dof)
            elif self.disturbance == "none":
                d = NoDisturbance(dof=dof)
            else:
                raise ValueError(f"disturbance must be 'paper', 'none' or a callable, got {self.disturbance!r}")
        elif callable(self.disturbance):
            d = self.disturbance
        else:
            raise ValueError(f"disturbance must be 'paper', 'none' or a callable, got {self.disturbance!r}")
        self.disturbance_table = sample_on_grid(d, self.n_steps, self.dt, self.n_substeps, dof)
        noise = np.asarray(self.disturbance_noise_std, dtype=float)
        if noise.ndim > 1 or noise.size not in (1, dof) or not (np.isfinite(noise).all() and (noise >= 0).all()):
            raise ValueError(f"disturbance_noise_std must be a scalar or ({dof},) array >= 0 [N m, N]")
        self.disturbance_noise_std = noise
        # settings vector for the kernel
        s = np.zeros(lay.N_SETTINGS)
        s[lay.C_W_TRACK] = w["tracking"]
        s[lay.C_W_EFFORT] = w["effort"]
        s[lay.C_W_LATERAL] = w["lateral"]
        s[lay.C_TRACK_SCALE] = self.tracking_scale
        s[lay.C_LATERAL_SCALE] = self.lateral_scale
        s[lay.C_MIN_TENSION] = self.min_tension
        s[lay.C_MAX_LOAD_ERROR] = self.max_load_error
        s[lay.C_TERMINATE_ON_SLACK] = 1.0 if self.terminate_on_slack else 0.0
        s[lay.C_DT] = self.dt
        s[lay.C_N_SUBSTEPS] = self.n_substeps
        s[lay.C_W_SLEWING] = w["slewing"]
        s[lay.C_SLEWING_TRACKING_SCALE] = self.slewing_tracking_scale
        self.settings = s
        self.layout = lay.observation_layout(dof)
        self.n_obs = n_obs
        self.state_layout = lay.state_record_layout(dof)
        #: width W of the plant's (2, W) kernel state (dof rigid, dof + 3 elastic)
        self.state_width = lay.plant_state_width(dof, self.cable)
        self.step_layout = lay.step_record_layout(dof)
        self.rope_layout = lay.rope_record_layout(dof)
        self.info_layout = lay.info_record_layout(dof)
        self.log_step64_layout = lay.log_step64_layout(dof, self.cable)
        self.log_step32_layout = lay.log_step32_layout(dof, self.cable)
        #: where the trial metrics find their inputs in the envs' log buffers and reference tables
        self.log_columns = log_columns(self.state_layout, self.log_step64_layout, self.log_step32_layout,
                                       self.ref_layout)
        self.obs_low, self.obs_high = self._observation_bounds(dof)
        self.obs_low_f32 = self.obs_low.astype(np.float32)
        self.obs_high_f32 = self.obs_high.astype(np.float32)
        # the initial state, the same in every trial: q(0) = q_d(0), q_dot(0) = q_d_dot(0) (elastic: at rest on
        # its ropes, docs/model.md s. 10.1), by the envs' own reset kernel
        state0 = np.empty((2, self.state_width))
        obs0 = np.empty(n_obs, dtype=np.float32)
        info0 = np.empty(lay.width(self.info_layout))
        st = tr.env_reset_kernel(state0, np.array(self.ref_table), self.params.payload_mass, np.array(self.params.vector()), dof == 9,
                                 self.settings, obs0, self.obs_low, self.obs_high, info0, np.empty((1, 1, 1)), False,
                                 self.rope)
        if st != 0 or not (np.all(obs0 >= self.obs_low_f32) and np.all(obs0 <= self.obs_high_f32)):
            raise ValueError(f"the reference's initial state is not a valid configuration (status {st})")
        self.initial_state = state0
        self.initial_observation = obs0
        #: the info record of a trial's start (:func:`layouts.info_record_layout`)
        self.initial_info_record = info0
        self.initial_state_record = np.ascontiguousarray(info0[: lay.width(self.state_layout)])
        #: |P_d(0) - P(0)| of the initial state [m]
        self.initial_load_error = float(info0[self.info_layout["scalars"]][lay.S_LOAD_ERROR])
        for a in (self.initial_state, self.initial_observation, self.initial_state_record, self.initial_info_record):
            a.setflags(write=False)

    def plant_substeps(self, *payload_masses: float) -> int:
        """The elastic plant's RK4 sub-steps for these loads: ``ElasticCPMMCModel.plant_substeps`` over the
        reference's states (docs/model.md s. 10.7), the largest over the masses (a lighter load has faster modes)."""
        jr = self.joint_reference
        return max(self.plant_model.plant_substeps(self.dt, jr.q, jr.P, payload_mass=float(m)) for m in payload_masses)

    @property
    def has_noise(self) -> bool:
        """Whether a seeded non-repetitive disturbance noise is added to each trial."""
        return bool(np.any(self.disturbance_noise_std > 0))

    def disturbance_for_trial(self, rng: np.random.Generator) -> np.ndarray:
        """The trial's disturbance table: the repetitive part plus, if configured, seeded noise."""
        if not self.has_noise:
            return self.disturbance_table
        noise = SmoothNoise(self.disturbance_noise_std, self.model.dof, self.duration, rng)
        return self.disturbance_table + sample_on_grid(noise, self.n_steps, self.dt, self.n_substeps, self.model.dof)

    def _observation_bounds(self, dof):
        """Finite bounds; leaving them ends the episode (``state_out_of_bounds``)."""
        ang = 2 * math.pi
        length = 100.0
        low = np.empty(lay.observation_size(dof))
        high = np.empty(lay.observation_size(dof))
        obs_slice = self.layout
        per_joint = np.array([ang] * 3 + [length] * (dof - 3))
        low[obs_slice["joint_error"]], high[obs_slice["joint_error"]] = -per_joint, per_joint
        low[obs_slice["joint_velocity_error"]], high[obs_slice["joint_velocity_error"]] = -50.0, 50.0
        low[obs_slice["q"]] = np.array([-ang] * 3 + [0.0] * (dof - 3))
        high[obs_slice["q"]] = per_joint
        low[obs_slice["qdot"]], high[obs_slice["qdot"]] = -50.0, 50.0
        low[obs_slice["load_position_error"]], high[obs_slice["load_position_error"]] = -50.0, 50.0
        low[obs_slice["load_velocity_error"]], high[obs_slice["load_velocity_error"]] = -100.0, 100.0
        low[obs_slice["phase"]], high[obs_slice["phase"]] = 0.0, 1.0
        return low, high

    def termination_reason(self, code: int) -> str | None:
        """The ``info["termination_reason"]`` of a kernel code (None for 0, still running; :mod:`cpmmc_gym.status`)."""
        return termination_reason(code)


def reference_table(model: CPMMCModel, jr: JointReference, phase: np.ndarray) -> np.ndarray:
    """The reference table (K + 1, :func:`layouts.reference_layout`) the task kernel reads, of a joint reference.

    ``phase`` (K + 1,) is t / T.  The column ``tension_per_kg`` holds the rigid plant's cable tensions along the
    path per kg of load (the winch rows of the inverse dynamics see the load alone, docs/model.md s. 9.1): the
    elastic plant's initial stretch and quasi-static tension.
    """
    ref_cols = lay.reference_layout(model.dof)
    table = np.empty((jr.q.shape[0], lay.width(ref_cols)))
    tension_per_kg = -model.inverse_dynamics(jr.q, jr.q_dot, jr.q_ddot, payload_mass=1.0)[:, 3:6]
    for key, values in (("q", jr.q), ("qdot", jr.q_dot), ("qddot", jr.q_ddot), ("P", jr.P), ("P_dot", jr.P_dot),
                        ("phase", np.asarray(phase)[:, None]), ("tension_per_kg", tension_per_kg)):
        table[:, ref_cols[key]] = values
    return table


def trial_setup_arguments(namespace: dict) -> dict:
    """The :class:`TrialSetup` arguments found in ``namespace`` (an env ``__init__``'s ``locals()``)."""
    return {f.name: namespace[f.name] for f in fields(TrialSetup) if f.init}


def build_trial_log(setup: "TrialSetup", log_state: np.ndarray, log64: np.ndarray, log32: np.ndarray, k: int,
                    termination_reason: str | None, trial: int, payload_mass: float,
                    ref_table: np.ndarray | None = None, plant_mass: float | None = None,
                    times: np.ndarray | None = None, extra: dict | None = None) -> TrialLog:
    """The :class:`TrialLog` of one env's trial from its log buffers, up to step ``k``.

    ``log_state`` (K + 1, state record), ``log64`` (K, float64 step record)
    and ``log32`` (K, float32 step record) are the env's preallocated buffers
    (:mod:`cpmmc_gym.envs.layouts`).  :func:`build_trial_logs` for one env:
    see there.
    """
    return build_trial_logs(
        setup, log_state[:, None], log64[:, None], log32[:, None], ONE_ENV, np.array([k]), [termination_reason], [trial],
        [payload_mass], ref_tables=None if ref_table is None else [ref_table],
        plant_masses=None if plant_mass is None else [plant_mass], times=times,
        extras=None if extra is None else [extra],
    )[0]


#: the envs of a batch of one, (0,), for the single env's calls of the batched log and metrics builders (writable:
#: typed as the vector env's env indices, one compiled specialization)
ONE_ENV = np.zeros(1, dtype=np.int64)


def build_trial_logs(setup: "TrialSetup", log_state: np.ndarray, log64: np.ndarray, log32: np.ndarray,
                     envs: np.ndarray, k: np.ndarray, termination_reasons, trials, payload_masses,
                     ref_tables=None, plant_masses=None, times: np.ndarray | None = None,
                     extras=None, give_buffers: bool = False, rows_out: list | None = None) -> list[TrialLog]:
    """The :class:`TrialLog` of the trials of the envs ``envs`` from their log buffers, env ``envs[j]`` up to
    step ``k[j]``.  One implementation for the single and the vector env.

    Parameters
    ----------
    setup : TrialSetup
    log_state : (K + 1, N, state record) float64
    log64 : (K, N, float64 step record) float64
    log32 : (K, N, float32 step record) float32
        The envs' preallocated buffers, time major (:mod:`cpmmc_gym.envs.transition`).
    envs, k : (M,) int
        The envs, and the step each one's trial ended at.
    termination_reasons, trials, payload_masses : sequences of length M
        Each log's ``termination_reason``, ``trial`` and ``payload_mass`` (the nominal load).
    ref_tables : sequence of M (K + 1, .) arrays, optional
        Each env's reference table (default: the setup's for all).
    plant_masses : sequence of M floats, optional
        Each env's plant load [kg] (default: the setup's), the factor of the quasi-static tensions.
    times : (K + 1,) array, optional
        The control instants (default: the setup's).
    extras : sequence of M dicts, optional
        More entries for each log.
    give_buffers : bool
        The caller gives the buffers to the logs and writes into them no more (the vector env, when all
        its envs end at the same step, goes on in spare buffers): the logs view the buffers' rows instead
        of a copy of them.
    rows_out : list, optional
        Receives, per group of envs that ended at the same step, ``(positions, k, log_state, log64,
        log32)``: the group's positions in ``envs``, its step and the arrays its logs view, time major
        ((k + 1, m, .), (k, m, .); writable, typed as the buffers), so that the metrics can read the
        group's rows where they lie side by side and just passed through the cache, not scattered
        over the buffers again (the vector env).

    Returns
    -------
    list of TrialLog
        Every array of a log is a read-only view: of one copy of the rows of the envs that ended at the
        same step (taken at once, so later trials never change it), of the given buffers, or of the
        reference table.

    Notes
    -----
    On the elastic plant the log also holds, per step (K, 3): ``rope_stretch`` [m] and ``rope_slack``
    (bool, stretch <= 0) at the step's end, ``rope_peak_tension`` [N] over the step's sub-step grid,
    ``rope_snaps`` (int, slack -> taut events in the step), and ``quasi_static_tensions`` [N], the rigid
    plant's tensions that carry the load along the reference at the step's end (the reference table's
    ``tension_per_kg`` times the plant's load).
    """
    envs = np.asarray(envs, dtype=np.int64)
    times = setup.times_ro if times is None else times
    masses = [setup.params.payload_mass] * envs.size if plant_masses is None else list(plant_masses)
    groups = {}  # the envs that ended at the same step share one copy of their rows
    for j, kk in enumerate(np.asarray(k).tolist()):
        groups.setdefault(kk, []).append(j)
    sl, st, s32 = setup.state_layout, setup.log_step64_layout, setup.log_step32_layout
    q, qdot, pos = sl["q"], sl["qdot"], sl["load_position"]
    tau, dist, tension, power, reward = (st[key] for key in ("tau", "tau_disturbance", "cable_tensions",
                                                              "actuator_powers", "reward"))
    lateral, slack = s32["lateral_forces"], s32["slack"].start
    logs = [None] * envs.size
    # Python lists: their items are ints, floats and strings already (a numpy item is converted at each access)
    reasons, trial_numbers = list(termination_reasons), np.asarray(trials).tolist()
    loads = np.asarray(payload_masses, dtype=float).tolist()
    for kk, group in groups.items():
        rows = envs[group]
        bases = [_rows_copy(buf, rows, n, give_buffers) for buf, n in ((log_state, kk + 1), (log64, kk), (log32, kk))]
        if rows_out is not None:
            rows_out.append((group, kk, *bases))
        ls, lp, l32 = (_read_only(b.transpose(1, 0, 2)) for b in bases)
        # each log's step arrays: (block, column) of the group's copied rows, viewed on first access
        from_rows = {"q": (ls, q), "qdot": (ls, qdot), "load_position": (ls, pos), "tau": (lp, tau),
                     "tau_disturbance": (lp, dist), "cable_tensions": (lp, tension), "lateral_forces": (l32, lateral),
                     "actuator_powers": (lp, power), "slack": (_read_only(l32[:, :, slack] > 0.0), None),
                     "reward": (lp, reward.start)}
        ref = None if ref_tables is not None else _ref_views(setup, setup.ref_table, kk)
        if setup.elastic:
            ropes = _rope_rows(setup, lp, l32)
            if ref is not None:  # one table for all: the quasi-static tensions of the whole group at once
                ropes["quasi_static_tensions"] = _read_only(
                    ref["quasi_static_tensions"][None] * np.array([masses[j] for j in group])[:, None, None])
            from_rows.update({key: (v, None) for key, v in ropes.items()})
        template = {key: _FROM_ROWS for key in _LOG_KEYS}  # the log's keys in order
        template["t"] = times[: kk + 1]
        if ref is not None:
            template.update((key, ref[key]) for key in ("q_desired", "qdot_desired", "load_reference"))
        if setup.elastic:
            template.update((key, _FROM_ROWS) for key in ropes)
        for n, j in enumerate(group):
            data = template.copy()
            if ref_tables is not None:
                ref = _ref_views(setup, ref_tables[j], kk)
                data["q_desired"], data["qdot_desired"] = ref["q_desired"], ref["qdot_desired"]
                data["load_reference"] = ref["load_reference"]
                if setup.elastic and "quasi_static_tensions" not in ropes:
                    data["quasi_static_tensions"] = _read_only(ref["quasi_static_tensions"] * float(masses[j]))
            data["termination_reason"] = reasons[j]
            data["trial"] = trial_numbers[j]
            data["payload_mass"] = loads[j]
            if extras is not None and extras[j]:
                data.update(extras[j])
            logs[j] = TrialLog(data, from_rows, n)
    return logs


#: a trial log's keys in order (the elastic plant's rope keys follow them, then the extras)
_LOG_KEYS = ("t", "q", "qdot", "q_desired", "qdot_desired", "load_position", "load_reference", "tau",
             "tau_disturbance", "cable_tensions", "lateral_forces", "actuator_powers", "slack", "reward",
             "termination_reason", "trial", "payload_mass")


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _rows_copy(buffer: np.ndarray, rows: np.ndarray, n: int, given: bool = False) -> np.ndarray:
    """A copy of the first ``n`` steps of envs ``rows`` of a time-major (K, N, .) buffer, time major
    ((n, m, .), C-contiguous; one env: a slice's copy).  A ``given`` buffer's rows of all its envs are
    viewed, not copied.  ``np.take`` along the env axis: the same values as ``buffer[:n, rows]``,
    1.8x as fast for rows scattered over the buffer (a sixteenth of 1024 envs, from memory)."""
    if rows.size == 1 and not given:
        i = int(rows[0])
        return buffer[:n, i : i + 1].copy()
    if rows.size == buffer.shape[1] and np.array_equal(rows, np.arange(rows.size)):  # all envs: one block
        return buffer[:n] if given else buffer[:n].copy()
    return np.take(buffer[:n], rows, axis=1)


def _rope_rows(setup: TrialSetup, lp: np.ndarray, l32: np.ndarray) -> dict:
    """The rope arrays of a group's copied step rows (m, k, 3), read-only, in the log's order (the
    quasi-static tensions come last, from the reference)."""
    st, s32 = setup.log_step64_layout, setup.log_step32_layout
    stretch = lp[:, :, st["rope_stretch"]]
    return {"rope_stretch": stretch, "rope_slack": _read_only(stretch <= 0.0),
            "rope_peak_tension": lp[:, :, st["rope_peak_tension"]],
            "rope_snaps": _read_only(l32[:, :, s32["rope_snaps"]].astype(np.int64))}


def _ref_views(setup: TrialSetup, table: np.ndarray, k: int) -> dict:
    """Read-only views of ``table``'s desired path up to step ``k``; on the elastic plant also its tensions
    per kg of steps 0..k-1 (rows 1..k) under ``quasi_static_tensions``."""
    rl = setup.ref_layout
    out = {"q_desired": table[: k + 1, rl["q"]], "qdot_desired": table[: k + 1, rl["qdot"]],
           "load_reference": table[: k + 1, rl["P"]]}
    if table.flags.writeable:  # views of a read-only table (the setup's) are read-only already
        for a in out.values():
            a.flags.writeable = False
    if setup.elastic:
        out["quasi_static_tensions"] = table[1 : k + 1, rl["tension_per_kg"]]
    return out


def _deprecated_reference(env) -> JointReference:
    """Deprecated alias of ``joint_reference`` (the ``reference`` argument is ``reference_path``)."""
    warnings.warn(
        "env.reference is deprecated: use env.joint_reference (the JointReference) or env.reference_path "
        "(the CartesianPath given as reference=)", DeprecationWarning, stacklevel=2,
    )
    return env.joint_reference


#: the envs' deprecated ``reference`` attribute (read-only), kept until every caller reads ``joint_reference``
deprecated_reference_property = property(_deprecated_reference)
