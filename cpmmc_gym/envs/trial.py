"""Everything that defines one trial, shared by the single and the vector env.

:class:`TrialSetup` validates the env's keyword arguments and builds the
model, the reference on the control grid, the repetitive disturbance table,
the action limits, the observation bounds and the reward settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..disturbances import NoDisturbance, PaperDisturbance, SmoothNoise, sample_on_grid
from .. import kinematics as kin
from ..dynamics import SINGULAR_MASS_MATRIX
from ..model import CPMMCModel
from ..params import CPMMCParams
from ..trajectory import CartesianPath, HelixPath, JointReference
from . import transition as tr

#: Default actuator limits: slewing torque [N m], winch force [N], cylinder force [N].
#: Chosen (the paper gives none) an order of magnitude above the largest
#: efforts of the paper's figures and of our 10 t runs (slewing ~1e4 N m with
#: plant-scaled gains, cable ~4e4 N static for 10 t, cylinders ~3e5 N).
DEFAULT_ACTION_LIMITS = {"slewing": 2.0e5, "winch": 2.0e5, "cylinder": 2.0e6}

DEFAULT_REWARD_WEIGHTS = {"tracking": 1.0, "effort": 0.1, "lateral": 0.1}

TERMINATION_REASONS = {
    kin.NO_INTERSECTION: "infeasible_geometry",
    kin.COLLINEAR_TIPS: "singular_geometry",
    kin.LOAD_IN_TIP_PLANE: "singular_geometry",
    kin.NON_FINITE: "non_finite_state",
    kin.OUTSIDE_WORKSPACE: "infeasible_geometry",
    SINGULAR_MASS_MATRIX: "singular_geometry",
    tr.CABLE_SLACK: "cable_slack",
    tr.LOAD_ERROR_LIMIT: "load_error_limit",
    tr.LOAD_BELOW_GROUND: "load_below_ground",
    tr.STATE_OUT_OF_BOUNDS: "state_out_of_bounds",
}


def requested_trial(options: dict | None, seed: int | None) -> int | None:
    """The trial index a ``reset`` asks for, shared by the single and the vector env.

    ``options={"trial": j}`` sets it explicitly; a seeded reset starts a new,
    reproducible experiment at trial 0; otherwise None (the next trial).
    """
    options = options or {}
    unknown = set(options) - {"trial"}
    if unknown:
        raise ValueError(f"reset options must be among ['trial'], got {sorted(unknown)}")
    if "trial" in options:
        j = options["trial"]
        if not (isinstance(j, (int, np.integer)) and not isinstance(j, bool) and j >= 0):
            raise ValueError(f"options['trial'] must be an integer >= 0, got {j!r}")
        return int(j)
    return 0 if seed is not None else None


def _positive(name, value, upper=math.inf):
    if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value) and 0 < value < upper):
        raise ValueError(f"{name} must be a finite number in (0, {upper}), got {value!r}")
    return float(value)


@dataclass
class TrialSetup:
    """Validated description of one repeated trial (see :class:`CPMMCEnv` for the arguments)."""

    payload_mass: float | None = None
    luffing: str | None = None
    duration: float = 4.0
    dt: float = 0.01
    n_substeps: int = 1
    disturbance: str | Callable = "paper"
    disturbance_noise_std: float | np.ndarray = 0.0
    reference: CartesianPath | None = None
    reward_weights: dict | None = None
    tracking_scale: float = 0.25
    lateral_scale: float = 1000.0
    min_tension: float = 0.0
    terminate_on_slack: bool = True
    max_load_error: float = 2.0
    observation_noise_std: float = 0.0
    action_limits: dict | np.ndarray | None = None
    params: CPMMCParams | None = None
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
        if changes:
            self.params = self.params.replace(**changes)
        self.payload_mass = self.params.payload_mass
        self.luffing = self.params.luffing
        self.model = CPMMCModel(self.params)
        dof = self.model.dof
        self.duration = _positive("duration", self.duration, 3600.0)
        self.dt = _positive("dt", self.dt, 1.0)
        if not (isinstance(self.n_substeps, (int, np.integer)) and 1 <= self.n_substeps <= 1000):
            raise ValueError(f"n_substeps must be an integer in [1, 1000], got {self.n_substeps!r}")
        self.n_steps = int(round(self.duration / self.dt))
        if self.n_steps < 1 or abs(self.n_steps * self.dt - self.duration) > 1e-9 * self.duration:
            raise ValueError(f"duration ({self.duration}) must be a whole multiple of dt ({self.dt})")
        self.tracking_scale = _positive("tracking_scale", self.tracking_scale)
        self.lateral_scale = _positive("lateral_scale", self.lateral_scale)
        self.max_load_error = _positive("max_load_error", self.max_load_error)
        if not (isinstance(self.min_tension, (int, float)) and math.isfinite(self.min_tension)):
            raise ValueError(f"min_tension must be a finite number [N], got {self.min_tension!r}")
        n_obs = 4 * dof + 7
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
            unknown = set(self.reward_weights) - set(w)
            if unknown:
                raise ValueError(f"reward_weights keys must be among {sorted(w)}, got {sorted(unknown)}")
            w.update(self.reward_weights)
        for k, v in w.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"reward_weights[{k!r}] must be a finite number >= 0, got {v!r}")
        self.reward_weights = w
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
        self.joint_reference = JointReference.from_path(self.model, path, self.times)
        self.phase = np.ascontiguousarray(self.times / self.duration)
        jr = self.joint_reference
        ref_cols = tr.reference_layout(dof)  # the columns the transition kernel reads
        self.ref_table = np.empty((self.n_steps + 1, ref_cols["phase"].stop))
        for key, values in (("q", jr.q), ("qdot", jr.q_dot), ("P", jr.P), ("P_dot", jr.P_dot), ("phase", self.phase[:, None])):
            self.ref_table[:, ref_cols[key]] = values
        self.ref_table.setflags(write=False)
        # what info reports of the reference: q_d, q_d_dot, q_d_ddot, P_d (copied once per trial by the env)
        self.desired_layout = {
            "q_desired": slice(0, dof),
            "qdot_desired": slice(dof, 2 * dof),
            "qddot_desired": slice(2 * dof, 3 * dof),
            "load_reference": slice(3 * dof, 3 * dof + 3),
        }
        self.desired_table = np.ascontiguousarray(np.hstack([jr.q, jr.q_dot, jr.q_ddot, jr.P]))
        self.desired_table.setflags(write=False)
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
        s = np.zeros(tr.N_SETTINGS)
        s[tr.C_W_TRACK] = w["tracking"]
        s[tr.C_W_EFFORT] = w["effort"]
        s[tr.C_W_LATERAL] = w["lateral"]
        s[tr.C_TRACK_SCALE] = self.tracking_scale
        s[tr.C_LATERAL_SCALE] = self.lateral_scale
        s[tr.C_MIN_TENSION] = self.min_tension
        s[tr.C_MAX_LOAD_ERROR] = self.max_load_error
        s[tr.C_TERMINATE_ON_SLACK] = 1.0 if self.terminate_on_slack else 0.0
        s[tr.C_DT] = self.dt
        s[tr.C_N_SUBSTEPS] = self.n_substeps
        self.settings = s
        self.layout = tr.observation_layout(dof)
        self.state_layout = tr.state_record_layout(dof)
        self.step_layout = tr.step_record_layout(dof)
        self.obs_low, self.obs_high = self._observation_bounds(dof)
        self.obs_low_f32 = self.obs_low.astype(np.float32)
        self.obs_high_f32 = self.obs_high.astype(np.float32)
        # the initial state, the same in every trial: q(0) = q_d(0), q_dot(0) = q_d_dot(0)
        self.initial_state = np.ascontiguousarray(np.stack([jr.q[0], jr.q_dot[0]]))
        obs0 = np.empty(n_obs)
        P0 = np.empty(3)
        st = tr.observe_kernel(jr.q[0], jr.q_dot[0], self.params.vector(), dof == 9, self.ref_table[0], obs0, P0)
        if st != 0 or not (np.all(obs0 >= self.obs_low) and np.all(obs0 <= self.obs_high)):
            raise ValueError(f"the reference's initial state is not a valid configuration (status {st})")
        self.initial_observation = obs0.astype(np.float32)
        self.initial_state_record = np.concatenate([jr.q[0], jr.q_dot[0], P0])
        for a in (self.initial_state, self.initial_observation, self.initial_state_record):
            a.setflags(write=False)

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
        low = np.empty(4 * dof + 7)
        high = np.empty(4 * dof + 7)
        lay = self.layout
        per_joint = np.array([ang] * 3 + [length] * (dof - 3))
        low[lay["joint_error"]], high[lay["joint_error"]] = -per_joint, per_joint
        low[lay["joint_velocity_error"]], high[lay["joint_velocity_error"]] = -50.0, 50.0
        low[lay["q"]] = np.array([-ang] * 3 + [0.0] * (dof - 3))
        high[lay["q"]] = per_joint
        low[lay["qdot"]], high[lay["qdot"]] = -50.0, 50.0
        low[lay["load_error"]], high[lay["load_error"]] = -50.0, 50.0
        low[lay["load_velocity_error"]], high[lay["load_velocity_error"]] = -100.0, 100.0
        low[lay["phase"]], high[lay["phase"]] = 0.0, 1.0
        return low, high

    def termination_reason(self, code: int) -> str | None:
        """The ``info["termination_reason"]`` of a kernel code (None for 0, still running)."""
        return None if code == 0 else TERMINATION_REASONS.get(int(code), f"status_{int(code)}")
