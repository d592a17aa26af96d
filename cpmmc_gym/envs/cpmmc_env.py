"""CPMMC-v0: three mobile cranes tracking the paper's helix, one episode per trial."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium import logger

from ..metrics import trial_metrics
from . import transition as tr
from .transition import (
    S_CLIPPED, S_LOAD_ERROR, S_MAX_LATERAL, S_MIN_TENSION, S_R_EFFORT, S_R_LATERAL, S_R_TRACK, S_REWARD, S_SLACK,
)
from .trial import TrialSetup, requested_trial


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
    ``qddot_desired``, ``load_reference`` at step k; ``load_error`` [m];
    for the step just taken ``tau_applied`` (after clipping),
    ``action_clipped``, ``tau_disturbance`` (at its start),
    ``cable_tensions``, ``lateral_forces`` [N], ``actuator_powers`` [W];
    the reward terms; the safety terms ``slack``, ``cost``,
    ``constraint_tension_margin``, ``constraint_lateral_force``; and
    ``termination_reason``.  The arrays are read-only and never shared
    between two calls (they are views of the trial's own log).  ``reset``
    returns the state, the desired state, ``trial``, ``k`` and ``t``.

    ## Rewards

    r = w_track exp(-|P - P_d| / 0.25 m) - w_effort mean((tau / limit)^2)
    - w_lateral mean(|F_lat|) / 1000 N, defaults w = (1, 0.1, 0.1).  Why: it
    ranks controllers as the paper does, load tracking first, then effort and
    the lateral (off-plane) load on the booms; the tracking term is bounded in
    [0, 1] so that a failing episode cannot earn more by ending early.  The
    terms are in ``info["reward_tracking"]``, ``["reward_effort"]``,
    ``["reward_lateral"]``.  For constrained RL, ``info["cost"]`` is 1 on a
    step with a slack cable, ``info["constraint_tension_margin"]`` the
    smallest tension minus ``min_tension`` and
    ``info["constraint_lateral_force"]`` the largest |F_lat|.

    ## Starting State

    Deterministic: q(0) = IK(P_d(0)), q_dot(0) = q_d_dot(0) (MODEL.md s. 7).
    Each reset starts the next trial (``info["trial"]`` + 1); a reset with a
    ``seed`` starts a new experiment at trial 0, and ``options={"trial": j}``
    sets the index explicitly.

    ## Episode End

    Truncation at t = ``duration`` (the trial is over).  Termination, with
    ``info["termination_reason"]``: ``"cable_slack"`` (a tension below
    ``min_tension`` at any RK4 stage of the step, if ``terminate_on_slack``),
    ``"infeasible_geometry"`` / ``"singular_geometry"`` (no hanging
    configuration, collinear tips, load in the tips' plane),
    ``"non_finite_state"``, ``"load_error_limit"`` (|P - P_d| above
    ``max_load_error``), ``"load_below_ground"`` (Z < 0),
    ``"state_out_of_bounds"`` (the observation left its bounds).  When the
    step left the model's validity (the three geometry/finiteness reasons),
    the env rejects it and reports the last valid state, the one at the
    start of the step, so that nothing returned is NaN; the other reasons
    report the state reached.  ``info["cost"]`` and the constraint terms are
    there on every step for constrained RL.  On the last step
    ``info["trial_log"]`` holds the whole trial's arrays
    (:meth:`trial_log`) and ``info["trial_metrics"]`` its summary
    (``cpmmc_gym.metrics.trial_metrics``: per-joint max position and
    velocity errors, max and RMS load error, max lateral force per crane,
    max tension, max |power| per actuator, energy used, slack events).
    Stepping after the end warns and does nothing.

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
    | `n_substeps` | int | 1 | RK4 steps per control step (1 is within nanometres of 16; `tests/test_env_accuracy.py`) |
    | `disturbance` | str or callable | `"paper"` | `"paper"` (eq. 98), `"none"`, or `f(t: (K,)) -> (K, dof)` |
    | `disturbance_noise_std` | float or array | 0.0 | seeded non-repetitive noise on top [N m, N] |
    | `reference` | CartesianPath | helix (eq. 97) | desired load path (`cpmmc_gym.trajectory`) |
    | `reward_weights` | dict | `{"tracking": 1, "effort": 0.1, "lateral": 0.1}` | reward weights |
    | `tracking_scale` | float | 0.25 | length scale of the tracking term [m] |
    | `lateral_scale` | float | 1000.0 | force scale of the lateral term [N] |
    | `min_tension` | float | 0.0 | slack threshold [N] |
    | `terminate_on_slack` | bool | True | end the episode on slack (else count it in the log) |
    | `max_load_error` | float | 2.0 | termination bound on |P - P_d| [m] |
    | `observation_noise_std` | float or array | 0.0 | seeded Gaussian noise on the observation (scalar or per entry) |
    | `action_limits` | dict or array | see above | keys `slewing`, `winch`, `cylinder` |
    | `params` | CPMMCParams | Table 1 | full parameter set; `payload_mass` and `luffing`, when given, override its two fields |
    | `record_log` | bool | True | keep the trial log (off: faster, no `trial_log`) |
    | `render_mode` | str | None | `"human"` or `"rgb_array"` |

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(self, render_mode: str | None = None, record_log: bool = True, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.record_log = bool(record_log)
        self.setup = TrialSetup(**kwargs)
        s = self.setup
        self.model = s.model
        self.reference = s.joint_reference
        self.dof = d = self.model.dof
        self.dt = s.dt
        self.n_steps = s.n_steps
        self.action_space = spaces.Box(-s.action_limit.astype(np.float32), s.action_limit.astype(np.float32), dtype=np.float32)
        self.observation_space = spaces.Box(s.obs_low_f32, s.obs_high_f32, dtype=np.float32)
        self.observation_structure = dict(s.layout)
        self._p = self.model.params.vector()
        self._actuated = self.model.params.luffing == "actuated"
        self._mass = float(s.params.payload_mass)
        self._n_obs = 4 * d + 7
        self._state = np.array(s.initial_state)  # rows q, q_dot; updated in place by the kernel
        self._scratch = tr.make_scratch(d)
        # the kernel's per-env constants, bound once (reference, mass, parameters, settings, bounds, scratch)
        self._kernel_constants = (
            s.ref_table, self._mass, self._p, self._actuated, s.settings, s.action_limit, s.obs_low, s.obs_high,
            self._scratch,
        )
        self._min_tension = s.min_tension
        self._dist = s.disturbance_table
        self._obs_noise = bool(np.any(s.observation_noise_std > 0))
        self._times = s.times.tolist()
        self._action_shape = (d,)
        # record and reference columns, named in transition.py / trial.py
        sl, st, de = s.state_layout, s.step_layout, s.desired_layout
        self._w_state = sl["load_position"].stop
        self._w_step = st["scalars"].stop
        self._sc = st["scalars"]
        self._sl_q, self._sl_qd, self._sl_P = sl["q"], sl["qdot"], sl["load_position"]
        self._sl_tau, self._sl_dist = st["tau"], st["tau_disturbance"]
        self._sl_ten, self._sl_lat, self._sl_pow = st["cable_tensions"], st["lateral_forces"], st["actuator_powers"]
        self._sl_qdes, self._sl_qddes = de["q_desired"], de["qdot_desired"]
        self._sl_qdd, self._sl_Pd = de["qddot_desired"], de["load_reference"]
        self._trial = -1
        self._k = 0
        self._done = True
        self._termination_reason = None
        self._last_obs = s.initial_observation.copy()
        self._rec_state = s.initial_state_record  # latest state record (read-only)
        self._log_state = None  # (K + 1, 2 d + 3) per trial, fresh at every reset
        self._log_step = None  # (K, 3 d + 6 + N_SCALARS)
        self._desired = None  # this trial's read-only copy of setup.desired_table
        self._renderer = None

    # ------------------------------------------------------------------ API
    @property
    def trial(self) -> int:
        """Index j of the current trial (0 after the first reset)."""
        return self._trial

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        j = requested_trial(options, seed)
        self._trial = self._trial + 1 if j is None else j
        s = self.setup
        self._dist = s.disturbance_for_trial(self.np_random)
        self._state[:] = s.initial_state
        self._k = 0
        self._done = False
        self._termination_reason = None
        # Fresh arrays every trial: the (read-only) views handed out in info are
        # never shared between two calls, and stay valid after the trial.
        self._desired = np.array(s.desired_table)
        self._desired.flags.writeable = False
        if self.record_log:
            self._log_state = np.empty((self.n_steps + 1, self._w_state))
            self._log_step = np.empty((self.n_steps, self._w_step))
            self._log_state[0] = s.initial_state_record
            self._log_state_ro = self._log_state.view()
            self._log_state_ro.flags.writeable = False
            self._log_step_ro = self._log_step.view()
            self._log_step_ro.flags.writeable = False
            self._rec_state = self._log_state_ro[0]
        else:
            self._rec_state = s.initial_state_record.copy()
        rs = self._rec_state
        des = self._desired[0]
        info = self._state_info(0, 0.0, rs, des, float(np.linalg.norm(des[self._sl_Pd] - rs[self._sl_P])))
        info["termination_reason"] = None
        self._last_obs = self._observation(s.initial_observation.copy())
        if self.render_mode == "human":
            self.render()
        return self._last_obs, info

    def step(self, action):
        a = action
        if not (
            type(a) is np.ndarray and a.shape == self._action_shape and a.dtype.char in "fd" and a.flags.c_contiguous
        ):
            a = self._validate_action(action)
        if self._done:
            self._validate_action(action)  # bad actions are rejected even here
            logger.warn(
                "You are calling 'step()' even though this environment has already returned terminated = True "
                "or truncated = True. Call 'reset()' first; this step does nothing."
            )
            return self._last_obs.copy(), 0.0, self._termination_reason is not None, self._termination_reason is None, {
                "termination_reason": self._termination_reason
            }
        k = self._k
        if self.record_log:
            rs_w, rp_w = self._log_state[k + 1], self._log_step[k]
        else:
            rs_w, rp_w = np.empty(self._w_state), np.empty(self._w_step)
        obs = np.empty(self._n_obs, dtype=np.float32)
        code = tr.transition_kernel(self._state, a, k, self._dist, *self._kernel_constants, obs, rs_w, rp_w)
        if code < 0:
            raise ValueError(f"action must be finite [N m, N]; got {np.asarray(action).tolist()}")
        if self.record_log:
            rs, rp = self._log_state_ro[k + 1], self._log_step_ro[k]
        else:
            rs, rp = rs_w.view(), rp_w.view()
            rs.flags.writeable = False
            rp.flags.writeable = False
        self._rec_state = rs
        if self._obs_noise:
            obs = self._observation(obs)
        self._last_obs = obs
        kk = k + 1
        self._k = kk
        sc = rp_w[self._sc].tolist()
        terminated = code != 0
        truncated = (not terminated) and kk >= self.n_steps
        reward = sc[S_REWARD]
        des = self._desired[kk]
        info = self._state_info(kk, self._times[kk], rs, des, sc[S_LOAD_ERROR])
        info.update({
            "tau_applied": rp[self._sl_tau],
            "tau_disturbance": rp[self._sl_dist],
            "action_clipped": sc[S_CLIPPED] > 0.0,
            "cable_tensions": rp[self._sl_ten],
            "lateral_forces": rp[self._sl_lat],
            "actuator_powers": rp[self._sl_pow],
            "reward_tracking": sc[S_R_TRACK],
            "reward_effort": sc[S_R_EFFORT],
            "reward_lateral": sc[S_R_LATERAL],
            "slack": sc[S_SLACK] > 0.0,
            "cost": sc[S_SLACK],
            "constraint_tension_margin": sc[S_MIN_TENSION] - self._min_tension,
            "constraint_lateral_force": sc[S_MAX_LATERAL],
            "termination_reason": None,
        })
        if terminated or truncated:
            self._done = True
            self._termination_reason = self.setup.termination_reason(code)
            info["termination_reason"] = self._termination_reason
            if self.record_log:
                info["trial_log"] = self.trial_log()
                info["trial_metrics"] = trial_metrics(info["trial_log"], self.dt)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _state_info(self, k, t, rs, des, load_error) -> dict:
        """The info entries of a state: trial, time, step, true and desired state (read-only views)."""
        return {
            "trial": self._trial,
            "t": t,
            "k": k,
            "q": rs[self._sl_q],
            "qdot": rs[self._sl_qd],
            "q_desired": des[self._sl_qdes],
            "qdot_desired": des[self._sl_qddes],
            "qddot_desired": des[self._sl_qdd],
            "load_position": rs[self._sl_P],
            "load_reference": des[self._sl_Pd],
            "load_error": load_error,
        }

    def trial_log(self) -> dict:
        """Copies of the current trial's log arrays, up to the last step taken.

        Keys: ``t`` (K+1,) [s]; ``q``, ``qdot``, ``q_desired``, ``qdot_desired``
        (K+1, dof); ``load_position``, ``load_reference`` (K+1, 3) [m];
        ``tau`` (applied, after clipping), ``tau_disturbance``,
        ``actuator_powers`` (K, dof); ``cable_tensions``, ``lateral_forces``
        (K, 3) [N]; ``slack`` (K,) bool; ``reward`` (K,); and
        ``termination_reason``, ``trial``, ``payload_mass``.  Row k of the
        step arrays is the step from t_k to t_{k+1}.  After an invalid-state
        termination the last state row is the last valid state.
        """
        if not self.record_log:
            raise RuntimeError("trial_log() needs record_log=True")
        if self._log_state is None:
            raise RuntimeError("trial_log() needs a reset() first")
        k = self._k
        ls = self._log_state[: k + 1]
        lp = self._log_step[:k]
        ref = self.reference
        sl = self.setup.state_layout
        st = self.setup.step_layout
        sc = lp[:, st["scalars"]]
        return {
            "t": self.setup.times[: k + 1].copy(),
            "q": ls[:, sl["q"]].copy(),
            "qdot": ls[:, sl["qdot"]].copy(),
            "q_desired": ref.q[: k + 1].copy(),
            "qdot_desired": ref.q_dot[: k + 1].copy(),
            "load_position": ls[:, sl["load_position"]].copy(),
            "load_reference": ref.P[: k + 1].copy(),
            "tau": lp[:, st["tau"]].copy(),
            "tau_disturbance": lp[:, st["tau_disturbance"]].copy(),
            "cable_tensions": lp[:, st["cable_tensions"]].copy(),
            "lateral_forces": lp[:, st["lateral_forces"]].copy(),
            "actuator_powers": lp[:, st["actuator_powers"]].copy(),
            "slack": sc[:, tr.S_SLACK] > 0.0,
            "reward": sc[:, tr.S_REWARD].copy(),
            "termination_reason": self._termination_reason,
            "trial": self._trial,
            "payload_mass": self.setup.params.payload_mass,
        }

    # ------------------------------------------------------------ internals
    def _validate_action(self, action) -> np.ndarray:
        if isinstance(action, (str, bytes)):
            raise ValueError(f"action must be a numeric array of shape ({self.dof},) [N m, N], got {action!r}")
        try:
            tau = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be a numeric array of shape ({self.dof},) [N m, N], got {action!r}") from exc
        if tau.shape != (self.dof,):
            raise ValueError(f"action must have shape ({self.dof},) [N m, N], got {tau.shape}")
        if not np.isfinite(tau).all():
            raise ValueError(f"action must be finite [N m, N]; got {tau.tolist()}")
        return np.ascontiguousarray(tau)

    def _observation(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` plus the configured seeded observation noise (in place), kept within the bounds."""
        if self._obs_noise:
            std = self.setup.observation_noise_std
            obs += (self.np_random.standard_normal(obs.shape) * std).astype(np.float32)
            np.clip(obs, self.observation_space.low, self.observation_space.high, out=obs)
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

            self._renderer = CPMMCRenderer(self.model, self.reference, self.render_mode)
        P = np.asarray(self._rec_state[self._sl_P])
        return self._renderer.draw(self._state[0].copy(), P, self._k * self.dt)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
