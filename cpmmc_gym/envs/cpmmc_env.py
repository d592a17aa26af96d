"""CPMMC-v0: three mobile cranes tracking the paper's helix, one episode per trial."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium import logger

from ..metrics import trial_metrics
from . import transition as tr
from .trial import TrialSetup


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
    normalised to [-1, 1] (SB3's checker warns about this): RL agents should
    act through ``cpmmc_gym.wrappers.ResidualActionWrapper``, whose space is
    [-1, 1].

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
    what the agent sees (``info`` keeps the true values).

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
    ``max_load_error``), ``"load_below_ground"``, ``"state_out_of_bounds"``.
    On the last step ``info["trial_log"]`` holds the whole trial's arrays and
    ``info["trial_metrics"]`` its summary (``cpmmc_gym.metrics.trial_metrics``).

    ## Arguments

    ```python
    env = gym.make("CPMMC-v0", payload_mass=3000.0, luffing="fixed")
    ```

    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `payload_mass` | float | 3000.0 | load mass m [kg] |
    | `luffing` | str | `"fixed"` | `"fixed"` (6 inputs, the paper's case) or `"actuated"` (9 inputs) |
    | `duration` | float | 4.0 | trial length T [s] (one helix revolution); the paper gives none |
    | `dt` | float | 0.01 | control step [s] |
    | `n_substeps` | int | 2 | RK4 sub-steps per control step |
    | `disturbance` | str or callable | `"paper"` | `"paper"` (eq. 98), `"none"`, or `f(t: (K,)) -> (K, dof)` |
    | `disturbance_noise_std` | float or array | 0.0 | seeded non-repetitive noise on top [N m, N] |
    | `reference` | CartesianPath | helix (eq. 97) | desired load path (`cpmmc_gym.trajectory`) |
    | `reward_weights` | dict | `{"tracking": 1, "effort": 0.1, "lateral": 0.1}` | reward weights |
    | `min_tension` | float | 0.0 | slack threshold [N] |
    | `terminate_on_slack` | bool | True | end the episode on slack (else count it in the log) |
    | `max_load_error` | float | 2.0 | termination bound on |P - P_d| [m] |
    | `observation_noise_std` | float or array | 0.0 | Gaussian noise on the observation |
    | `action_limits` | dict or array | see above | keys `slewing`, `winch`, `cylinder` |
    | `params` | CPMMCParams | Table 1 | full parameter set (mass and luffing come from the two arguments above) |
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
        self.dof = self.model.dof
        self.dt = s.dt
        self.n_steps = s.n_steps
        self.action_space = spaces.Box(-s.action_limit.astype(np.float32), s.action_limit.astype(np.float32), dtype=np.float32)
        self.observation_space = spaces.Box(s.obs_low.astype(np.float32), s.obs_high.astype(np.float32), dtype=np.float32)
        self.observation_structure = dict(s.layout)
        self._p = self.model.params.vector()
        self._actuated = self.model.params.luffing == "actuated"
        self._rows = 2 * s.n_substeps
        self._trial = -1
        self._k = 0
        self._done = True
        self._q = np.empty(self.dof)
        self._qdot = np.empty(self.dof)
        self._obs = np.zeros(4 * self.dof + 7)
        self._scalars = np.zeros(tr.N_SCALARS)
        self._tensions = np.zeros(3)
        self._lateral = np.zeros(3)
        self._power = np.zeros(self.dof)
        self._P_start = np.zeros(3)
        self._P = np.zeros(3)
        self._dist = s.disturbance_table
        self._termination_reason = None
        self._renderer = None
        K = self.n_steps
        d = self.dof
        self._log = {
            "t": s.times,
            "q": np.zeros((K + 1, d)),
            "qdot": np.zeros((K + 1, d)),
            "q_desired": self.reference.q,
            "qdot_desired": self.reference.q_dot,
            "load_position": np.zeros((K + 1, 3)),
            "load_reference": self.reference.P,
            "tau": np.zeros((K, d)),
            "tau_disturbance": np.zeros((K, d)),
            "cable_tensions": np.zeros((K, 3)),
            "lateral_forces": np.zeros((K, 3)),
            "actuator_powers": np.zeros((K, d)),
            "slack": np.zeros(K, dtype=bool),
            "reward": np.zeros(K),
        }

    # ------------------------------------------------------------------ API
    @property
    def trial(self) -> int:
        """Index j of the current trial (0 after the first reset)."""
        return self._trial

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
            self._trial = int(j)
        elif seed is not None:
            self._trial = 0  # a seeded reset starts a new, reproducible experiment
        else:
            self._trial += 1
        s = self.setup
        self._dist = s.disturbance_for_trial(self.np_random)
        ref = self.reference
        self._q[:] = ref.q[0]
        self._qdot[:] = ref.q_dot[0]
        self._k = 0
        self._done = False
        self._termination_reason = None
        tr.observe_kernel(self._q, self._qdot, self._p, self._actuated, ref.q[0], ref.q_dot[0],
                          ref.P[0], ref.P_dot[0], 0.0, self._obs, self._P)
        if self.record_log:
            self._log["q"][0] = self._q
            self._log["qdot"][0] = self._qdot
            self._log["load_position"][0] = self._P
        info = {
            "trial": self._trial,
            "t": 0.0,
            "k": 0,
            "q": self._q.copy(),
            "qdot": self._qdot.copy(),
            "q_desired": ref.q[0].copy(),
            "qdot_desired": ref.q_dot[0].copy(),
            "qddot_desired": ref.q_ddot[0].copy(),
            "load_position": self._P.copy(),
            "load_reference": ref.P[0].copy(),
            "load_error": 0.0,
            "termination_reason": None,
        }
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def step(self, action):
        tau = self._validate_action(action)
        if self._done:
            logger.warn(
                "You are calling 'step()' even though this environment has already returned terminated = True "
                "or truncated = True. Call 'reset()' first; this step does nothing."
            )
            return self._observation(), 0.0, self._termination_reason is not None, self._termination_reason is None, {
                "termination_reason": self._termination_reason
            }
        s = self.setup
        ref = self.reference
        k = self._k
        clipped = np.clip(tau, -s.action_limit, s.action_limit)
        was_clipped = bool((clipped != tau).any())
        dist = self._dist[self._rows * k : self._rows * (k + 1) + 1]
        q_before = self._q.copy() if self.record_log else None
        qdot_before = self._qdot.copy() if self.record_log else None
        tr.transition_kernel(
            self._q, self._qdot, clipped, dist, s.params.payload_mass, self._p, self._actuated, s.dt, s.n_substeps,
            ref.q[k + 1], ref.q_dot[k + 1], ref.P[k + 1], ref.P_dot[k + 1], s.phase[k + 1],
            s.action_limit, s.settings, s.obs_low, s.obs_high,
            self._obs, self._scalars, self._tensions, self._lateral, self._power, self._P_start, self._P,
        )
        sc = self._scalars
        code = int(sc[tr.S_CODE])
        self._k = k + 1
        terminated = code != 0
        truncated = (not terminated) and self._k >= self.n_steps
        reward = float(sc[tr.S_REWARD])
        if self.record_log:
            log = self._log
            log["tau"][k] = clipped
            log["tau_disturbance"][k] = dist[0]
            log["cable_tensions"][k] = self._tensions
            log["lateral_forces"][k] = self._lateral
            log["actuator_powers"][k] = self._power
            log["slack"][k] = sc[tr.S_SLACK] > 0
            log["reward"][k] = reward
            if terminated and code < tr.CABLE_SLACK:
                # invalid state: the log ends with the last valid one
                log["q"][k + 1] = q_before
                log["qdot"][k + 1] = qdot_before
                log["load_position"][k + 1] = self._P_start
            else:
                log["q"][k + 1] = self._q
                log["qdot"][k + 1] = self._qdot
                log["load_position"][k + 1] = self._P
        kk = self._k
        info = {
            "trial": self._trial,
            "t": float(s.times[kk]),
            "k": kk,
            "q": self._q.copy(),
            "qdot": self._qdot.copy(),
            "q_desired": ref.q[kk].copy(),
            "qdot_desired": ref.q_dot[kk].copy(),
            "qddot_desired": ref.q_ddot[kk].copy(),
            "load_position": self._P.copy(),
            "load_reference": ref.P[kk].copy(),
            "load_error": float(sc[tr.S_LOAD_ERROR]),
            "tau_applied": clipped,
            "tau_disturbance": dist[0].copy(),
            "action_clipped": was_clipped,
            "cable_tensions": self._tensions.copy(),
            "lateral_forces": self._lateral.copy(),
            "actuator_powers": self._power.copy(),
            "reward_tracking": float(sc[tr.S_R_TRACK]),
            "reward_effort": float(sc[tr.S_R_EFFORT]),
            "reward_lateral": float(sc[tr.S_R_LATERAL]),
            "slack": bool(sc[tr.S_SLACK] > 0),
            "cost": float(sc[tr.S_SLACK]),
            "constraint_tension_margin": float(sc[tr.S_MIN_TENSION] - s.min_tension),
            "constraint_lateral_force": float(np.abs(self._lateral).max()),
            "termination_reason": None,
        }
        if terminated or truncated:
            self._done = True
            self._termination_reason = s.termination_reason(code)
            info["termination_reason"] = self._termination_reason
            if self.record_log:
                info["trial_log"] = self.trial_log()
                info["trial_metrics"] = trial_metrics(info["trial_log"], s.dt)
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, truncated, info

    def trial_log(self) -> dict:
        """Copies of the current trial's log arrays, up to the last step taken."""
        if not self.record_log:
            raise RuntimeError("trial_log() needs record_log=True")
        k = self._k
        out = {}
        for key, a in self._log.items():
            n = k if a.shape[0] == self.n_steps else k + 1
            out[key] = np.array(a[:n])
        out["termination_reason"] = self._termination_reason
        out["trial"] = self._trial
        out["payload_mass"] = self.setup.params.payload_mass
        return out

    # ------------------------------------------------------------ internals
    def _validate_action(self, action) -> np.ndarray:
        try:
            tau = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be a numeric array of shape ({self.dof},)") from exc
        if tau.shape != (self.dof,):
            raise ValueError(f"action must have shape ({self.dof},) [N m, N], got {tau.shape}")
        if not np.isfinite(tau).all():
            raise ValueError(f"action must be finite; got {tau.tolist()}")
        return tau

    def _observation(self) -> np.ndarray:
        obs = self._obs.astype(np.float32)
        std = self.setup.observation_noise_std
        if std.size and np.any(std > 0):
            obs = obs + (self.np_random.standard_normal(obs.shape) * std).astype(np.float32)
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
        return self._renderer.draw(self._q, self._P, self._k * self.dt)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
