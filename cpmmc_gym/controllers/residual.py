"""Residual policies: tau = base controller's tau + scale * policy(obs).

Two ways to size a unit residual action (``scale``) in joint space:

* :func:`default_residual_scale` -- fixed numbers, the same for every load;
* :func:`plant_residual_scale` -- scaled to the plant: the winch entries are
  proportional to the payload's weight, so that one policy means the same
  *relative* correction for a 3 t and a 10 t load.  The plant-scaled PD's
  gains and gravity feedforward are proportional to the load in the same way
  (its closed-loop errors are the same for 3, 5, 7 and 10 t), so a residual
  sized like this makes the whole loop nearly independent of the mass.  This
  is what the training scripts use (``training/``).

And one in load space (the scale dict ``{"kind": "load"}``,
:func:`load_residual_map`, docs/model.md s. 12.6): the action is a load
acceleration, a (3,) vector, and the joint forces that give it move the
cranes along the inverse kinematics (eqs. 32-35), so that on the nominal
model, at the reference, the booms stay in the cables' planes and the
residual has no lateral-force direction of its own.
"""

from __future__ import annotations

import numpy as np

from .base import Controller, env_info

__all__ = ["ResidualController", "ResidualRule", "default_residual_scale", "is_load_scale", "is_plant_scale",
           "load_residual_map", "plant_residual_scale", "residual_scale", "residual_torque"]

#: Slewing entry of :func:`plant_residual_scale` [N m].  The slewing inertia
#: (boom and turret, ~2.2e4 kg m^2 at the default 75 deg) does not depend on
#: the load, and the inverse-dynamics torque along the paper's helix beyond
#: gravity peaks at ~4.8e3 N m (7.8e3 N m at 70 deg), so 1e4 N m covers it.
PLANT_SLEWING_SCALE = 1.0e4
#: Winch entry of :func:`plant_residual_scale`, as a fraction of the load's
#: weight m g: the inertial winch force along the helix beyond gravity peaks
#: at ~0.37 m g (1.1e4 N for 3 t at 75 deg; 0.45 m g at 70 deg), so 0.5 m g
#: covers it.
PLANT_WINCH_FRACTION = 0.5
#: Cylinder entry of both scales [N].
CYLINDER_SCALE = 5.0e4
#: Load-space residual: a unit action is this fraction of g of load acceleration, per axis.  Choice: the
#: largest gravity error of the training distribution's payload mass error (true / nominal up to 1.4,
#: ``tasks.TaskDistribution``) is 0.4 g in the nominal model's units, and the references' horizontal
#: accelerations are well below it; the same 0.5 as :data:`PLANT_WINCH_FRACTION`.
LOAD_ACCELERATION_FRACTION = 0.5
#: The ``info`` entries :func:`load_residual_map` reads (the desired state of the step acted on, the nominal load).
LOAD_MAP_INFO_KEYS = ("q_desired", "load_reference", "payload_mass")


def default_residual_scale(dof: int) -> np.ndarray:
    """Physical size of a unit residual action: 2e4 N m (slewing), 1e4 N (winch), 5e4 N (cylinder).

    Choice: about a tenth of the slewing and a cable's static load for 10 t,
    enough to cancel the PD's tracking errors, small against the limits.
    """
    return np.array([2.0e4] * 3 + [1.0e4] * 3 + [CYLINDER_SCALE] * (dof - 6))


def _gravity(model=None) -> float:
    """g [m/s^2]: the model's ``params.gravity``, else the :class:`~cpmmc_gym.params.CPMMCParams` default."""
    if model is not None:
        return float(model.params.gravity)
    from ..params import CPMMCParams

    return float(CPMMCParams.gravity)


def plant_residual_scale(model=None, *, dof: int | None = None, payload_mass: float | None = None,
                         slewing: float = PLANT_SLEWING_SCALE, winch_fraction: float = PLANT_WINCH_FRACTION) -> np.ndarray:
    """Plant-scaled size of a unit residual action, shape (dof,) [N m, N].

    Slewing :data:`PLANT_SLEWING_SCALE` N m, winches
    :data:`PLANT_WINCH_FRACTION` * m g N (1.47e4 N for 3 t, 4.9e4 N for 10 t),
    cylinders :data:`CYLINDER_SCALE` N.

    Parameters
    ----------
    model : CPMMCModel, optional
        Gives ``dof``, the payload mass and g (``params.gravity``; without a
        model, the :class:`~cpmmc_gym.params.CPMMCParams` default).
    dof, payload_mass : optional
        Override (or replace, without a model) the model's; ``payload_mass``
        may be an array (N,), giving an (N, dof) batch.
    slewing, winch_fraction : float
        The slewing entry [N m] and the winch entry as a fraction of m g.
    """
    g = _gravity(model)
    if model is not None:
        dof = model.dof if dof is None else dof
        payload_mass = model.payload_mass if payload_mass is None else payload_mass
    if dof is None or payload_mass is None:
        raise ValueError("plant_residual_scale needs a model, or dof and payload_mass")
    m = np.asarray(payload_mass, dtype=float)
    if not (np.isfinite(m).all() and (m > 0).all()):
        raise ValueError(f"payload_mass must be finite and > 0 [kg], got {payload_mass!r}")
    if not (np.isfinite(slewing) and slewing >= 0 and np.isfinite(winch_fraction) and winch_fraction >= 0):
        raise ValueError(f"slewing and winch_fraction must be finite and >= 0, got {slewing!r}, {winch_fraction!r}")
    winch = float(winch_fraction) * g * m
    parts = [np.full(m.shape + (3,), float(slewing)), np.repeat(winch[..., None], 3, axis=-1)]
    if dof > 6:
        parts.append(np.full(m.shape + (dof - 6,), CYLINDER_SCALE))
    return np.concatenate(parts, axis=-1)


def is_plant_scale(scale) -> bool:
    """True when ``scale`` depends on the load (``"plant"`` or a plant dict): re-resolve it for a new mass."""
    return (isinstance(scale, str) and scale == "plant") or (isinstance(scale, dict) and not is_load_scale(scale))


def is_load_scale(scale) -> bool:
    """True for a load-space residual's scale, a dict ``{"kind": "load", ...}`` (:func:`load_residual_map`)."""
    return isinstance(scale, dict) and scale.get("kind") == "load"


def load_residual_map(model, info, single: bool | None = None) -> np.ndarray:
    """B = M(q_d) J_IK(P_d): the joint forces per unit load acceleration, (dof, 3) or (N, dof, 3) [kg, kg m].

    The load-space residual's torque is ``B @ (s * a)`` (:class:`ResidualRule` with a ``{"kind": "load"}``
    scale).  J_IK = dq/dP is the Jacobian of the paper's constrained inverse kinematics (eqs. 32-35, the
    boom in the cable's vertical plane) at the step's load reference P_d (``info["load_reference"]``), and
    M the nominal model's mass matrix (eqs. 42-50) at the desired joints q_d = IK(P_d)
    (``info["q_desired"]``) and the nominal load ``info["payload_mass"]``.  At rest on the reference,
    tau = G + B a gives q_ddot = J_IK a: the load accelerates by a and the cranes follow it along the
    inverse kinematics, so the cables stay in the booms' planes (no lateral force, docs/model.md s. 6).

    Why at the reference and not at the measured state (choice): the map is then a function of the task
    and the nominal model only, free of observation noise, the same in training and deployment, and the
    inverse kinematics is always valid on it (every task is feasible along its reference).

    Parameters
    ----------
    model : CPMMCModel
        The nominal model (``env.unwrapped.model``).
    info : mapping
        A single env's ``info`` ((dof,), (3,), scalar entries) or a vector env's ((N, ...) entries) with
        the keys :data:`LOAD_MAP_INFO_KEYS`.
    single : bool, optional
        Force the single-env form; default: inferred from ``info["load_reference"]``'s shape.
    """
    missing = [k for k in LOAD_MAP_INFO_KEYS if k not in info]
    if missing:
        raise ValueError(f"a load-space residual needs the step's info entries {list(LOAD_MAP_INFO_KEYS)}; "
                         f"missing {missing}")
    d = int(model.dof)
    P = np.asarray(info["load_reference"], dtype=np.float64)
    q = np.asarray(info["q_desired"], dtype=np.float64)
    if single is None:
        single = P.ndim == 1
    if P.shape[-1:] != (3,) or P.ndim > 2:
        raise ValueError(f"info['load_reference'] must have shape (3,) or (N, 3), got {P.shape}")
    P = P.reshape(-1, 3)
    n = P.shape[0]
    if q.shape[-1:] != (d,) or q.size != n * d:
        raise ValueError(f"info['q_desired'] must have shape ({d},) or ({n}, {d}) like load_reference, got {q.shape}")
    if single and n != 1:
        raise ValueError(f"single=True needs one env's info, got {n} rows of load_reference")
    q = q.reshape(n, d)
    m = np.asarray(info["payload_mass"], dtype=np.float64)
    if m.size not in (1, n):
        raise ValueError(f"info['payload_mass'] must be a scalar or (N,) with N = {n}, got shape {m.shape}")
    m = np.broadcast_to(m.reshape(-1), (n,))
    # J_IK column j = q_dot of the IK for a unit load velocity along axis j (exact derivatives of eqs. 32-35)
    _, qdot, _ = model.joint_trajectory(np.repeat(P, 3, axis=0), np.tile(np.eye(3), (n, 1)))
    J_ik = np.reshape(qdot, (n, 3, d)).transpose(0, 2, 1)
    M = np.reshape(model.mass_matrix(q, payload_mass=m), (n, d, d))
    B = M @ J_ik
    return B[0] if single else B


def residual_scale(scale, model=None, *, dof: int | None = None, payload_mass=None) -> np.ndarray:
    """Resolve a ``scale`` argument (the one resolver of the residual wrapper, controller and vector env).

    None or ``"default"``: :func:`default_residual_scale`; ``"plant"``:
    :func:`plant_residual_scale`; a dict ``{"kind": "plant", "slewing": ...,
    "winch_fraction": ...}``: :func:`plant_residual_scale` with those
    entries; an array: broadcast to (dof,), finite and >= 0.  A dict
    ``{"kind": "load", "acceleration_fraction": f}`` is the load-space
    residual's: (3,) load accelerations f g [m/s^2] (default
    :data:`LOAD_ACCELERATION_FRACTION`), whatever the load.

    Parameters
    ----------
    scale : see above
    model : CPMMCModel, optional
        Gives ``dof``, and for the plant kinds the payload mass and g;
        required for ``"plant"`` and plant dicts.
    dof : int, optional
        Without a model (the fixed kinds only).
    payload_mass : float or (N,) array, optional
        Override the model's load for the plant kinds (an (N,) array gives
        an (N, dof) batch); the fixed kinds ignore it and return (dof,).
    """
    if model is not None:
        dof = model.dof if dof is None else dof
    if dof is None:
        raise ValueError("residual_scale needs a model or dof")
    if is_load_scale(scale):
        spec = dict(scale)
        spec.pop("kind")
        f = spec.pop("acceleration_fraction", LOAD_ACCELERATION_FRACTION)
        if spec:
            raise ValueError(f"a load scale dict has the one entry 'acceleration_fraction'; unknown entries "
                             f"{sorted(spec)} in {scale!r}")
        if isinstance(f, bool) or not isinstance(f, (int, float, np.integer, np.floating)) or not (np.isfinite(f) and f > 0):
            raise ValueError("a load scale's acceleration_fraction must be finite and > 0 (a unit action is f g of "
                             f"load acceleration), got {f!r}")
        return np.full(3, float(f) * _gravity(model))
    if isinstance(scale, dict):
        spec = dict(scale)
        if spec.pop("kind", "plant") != "plant" or not set(spec) <= {"slewing", "winch_fraction"}:
            raise ValueError(f"a scale dict is {{'kind': 'plant', 'slewing': N m, 'winch_fraction': -}} or "
                             f"{{'kind': 'load', 'acceleration_fraction': -}}, got {scale!r}")
    elif isinstance(scale, str) and scale == "plant":
        spec = {}
    elif scale is None or (isinstance(scale, str) and scale == "default"):
        return default_residual_scale(dof)
    elif isinstance(scale, str):
        raise ValueError(f"scale must be 'default', 'plant', a plant dict, a load dict {{'kind': 'load'}} or an array "
                         f"of shape ({dof},), got {scale!r}")
    else:
        s = np.broadcast_to(np.asarray(scale, dtype=float), (dof,)).copy()
        if not (np.isfinite(s).all() and (s >= 0).all()):
            raise ValueError("scale must be finite and >= 0 [N m, N]")
        return s
    if model is None:
        raise ValueError(f"scale {scale!r} depends on the load: residual_scale needs the model")
    return plant_residual_scale(model, dof=dof, payload_mass=payload_mass, **spec)


def residual_torque(base_tau: np.ndarray, action: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """tau = base_tau + scale * clip(action, -1, 1), the combination of :class:`ResidualRule`.

    Works on one action (dof,) or a batch (N, dof) alike.  The action must be
    a real, finite numeric array of the scale's shape.
    """
    a = _real_array("residual action", action)
    if a.shape[-1:] != np.shape(scale)[-1:] or a.ndim < np.ndim(scale):
        raise ValueError(f"residual action must have shape {np.shape(scale)}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("residual action must be finite")
    return base_tau + scale * np.clip(a, -1.0, 1.0)


def _real_array(name: str, value) -> np.ndarray:
    """``value`` as a float64 array; complex, masked, string and object arrays are refused."""
    if isinstance(value, np.ma.MaskedArray) or isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a real numeric array, got {type(value).__name__}")
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


class ResidualRule:
    """The one residual rule: tau = base(obs, info) + scale(m) * clip(a, -1, 1), for one env or N envs.

    With a load scale (``{"kind": "load"}``) the action is a load acceleration and
    tau = base(obs, info) + B(info) (s * clip(a, -1, 1)), B the :func:`load_residual_map` of the step's
    reference: ``action_dim`` is 3, not dof.

    It drives the base controller through the protocol (``begin_trial`` on
    each env's reset, ``act``/``act_batch``, ``end_trial`` with the trial log)
    and sizes a unit action per env: a ``"plant"`` scale follows each env's
    ``info["payload_mass"]`` at every reset.  :class:`ResidualController`,
    :class:`cpmmc_gym.wrappers.ResidualActionWrapper`,
    :class:`cpmmc_gym.wrappers.ResidualVectorWrapper` and the SB3 adapter of
    ``training`` all combine through it.

    Parameters
    ----------
    base : Controller or None
        None: tau = scale * action.
    scale : None, "default", "plant", plant dict, load dict or (dof,) array
        Resolved by :func:`residual_scale`.
    model : CPMMCModel, optional
        Gives ``dof``, the load and g of a ``"plant"`` scale; required for a load scale.
    dof : int, optional
        Without a model.
    freeze_base : bool
        Never call the base's ``end_trial`` (an ILC memory stays fixed); a base
        with a ``frozen`` attribute (``RobustILC``) is switched to it.
    """

    def __init__(self, base: Controller | None, scale=None, model=None, dof: int | None = None,
                 freeze_base: bool = False):
        if model is not None:
            if dof is not None and model.dof != dof:
                raise ValueError(f"model has {model.dof} inputs, dof is {dof}")
            dof = model.dof
        if dof is None:
            raise ValueError("ResidualRule needs a model or dof")
        if not isinstance(freeze_base, (bool, np.bool_)):
            raise ValueError(f"freeze_base must be a bool, got {freeze_base!r}")
        if base is not None and getattr(base, "dof", dof) != dof:
            raise ValueError(f"base controller has {base.dof} outputs, the env {dof} inputs")
        self.base = base
        self.dof = int(dof)
        self.model = model
        self.scale_spec = scale
        self.load_space = is_load_scale(scale)
        if self.load_space and model is None:
            raise ValueError("a load-space residual (scale kind 'load') needs the env's model")
        self.scale = residual_scale(scale, model, dof=dof)  # validated once; (action_dim,)
        #: size of the action: dof, or 3 (a load acceleration) for a load scale
        self.action_dim = 3 if self.load_space else self.dof
        self._plant = is_plant_scale(scale)
        self._scale_env = self.scale[None].copy()
        self.freeze_base = bool(freeze_base)
        if self.freeze_base and hasattr(base, "frozen"):
            base.frozen = True  # else a new experiment's trial 0 would clear the ILC's memory

    def begin_trial(self, trial: int, info=None, index: int = 0) -> None:
        """An env's reset: the base's ``begin_trial`` and, for a plant scale, the env's load."""
        self._reserve(index + 1)
        if self._plant and info is not None and "payload_mass" in info:
            self._scale_env[index] = residual_scale(self.scale_spec, self.model,
                                                    payload_mass=float(info["payload_mass"]))
        if self.base is not None:
            self.base.begin_trial(trial, info, index)

    def begin_trials(self, info, indices) -> None:
        """:meth:`begin_trial` for the envs ``indices`` of a vector env's reset ``info``."""
        for i in np.asarray(indices).reshape(-1):
            self.begin_trial(int(info["trial"][i]), env_info(info, int(i)), int(i))

    def end_trial(self, trial_log, index: int = 0) -> None:
        """An env's trial is over: the base's ``end_trial`` unless frozen."""
        if self.base is not None and not self.freeze_base:
            self.base.end_trial(trial_log, index)

    def base_torque(self, obs, info, index: int = 0) -> np.ndarray:
        """The base's tau (dof,) for one env (zeros without a base)."""
        if self.base is None:
            return np.zeros(self.dof)
        return np.asarray(self.base.act(obs, info, index), dtype=np.float64)

    def base_torque_batch(self, obs, info, indices=None) -> np.ndarray:
        """The base's tau (N, dof) for N envs (zeros without a base)."""
        n = np.shape(obs)[0]
        if self.base is None:
            return np.zeros((n, self.dof))
        return np.asarray(self.base.act_batch(obs, info, indices), dtype=np.float64)

    def torque(self, base_tau, action, index=0, info=None) -> np.ndarray:
        """base_tau + scale * clip(action, -1, 1); ``index`` an env index, or (N,) indices for a batch.

        A load-space rule also needs ``info``, the step's (single env, or the rows of ``index``):
        base_tau + B(info) (scale * clip(action, -1, 1)).
        """
        if self._plant:
            self._reserve(int(np.max(index)) + 1)
            scale = self._scale_env[index]
        else:
            scale = self.scale if np.ndim(index) == 0 else np.broadcast_to(self.scale, (np.size(index), self.action_dim))
        if not self.load_space:
            return residual_torque(base_tau, action, scale)
        if info is None:
            raise ValueError("a load-space residual needs the step's info (its reference) to make its torque")
        if np.shape(action) != np.shape(scale):
            raise ValueError(f"a load-space residual action must have shape {np.shape(scale)}, got {np.shape(action)}")
        accel = residual_torque(np.zeros(np.shape(scale)), action, scale)  # validated s * clip(a): (3,) or (N, 3)
        B = load_residual_map(self.model, info, single=np.ndim(index) == 0)
        return base_tau + np.einsum("...ij,...j->...i", B, accel)

    def check_features(self, features) -> None:
        """Refuse policy features with a load scale: they are in units of a joint-space action."""
        if features is not None and self.load_space:
            raise ValueError("policy features are in units of a joint-space action: a load-space residual "
                             "(scale kind 'load') takes none")

    def scales(self, indices) -> np.ndarray:
        """The size of a unit action of the envs ``indices`` now, (N, action_dim) [N m, N; m/s^2 for a load scale]."""
        idx = np.asarray(indices, dtype=np.int64)
        self._reserve(int(idx.max()) + 1)
        return self._scale_env[idx].copy()

    def _reserve(self, n: int) -> None:
        if n > self._scale_env.shape[0]:
            extra = np.tile(self.scale, (n - self._scale_env.shape[0], 1))
            self._scale_env = np.vstack([self._scale_env, extra])


class ResidualController(Controller):
    """A base controller plus a learned residual policy, combined by :class:`ResidualRule`.

    Parameters
    ----------
    base : Controller or None
        PD, ILC, ... (None: the policy acts alone, tau = scale * action).
    policy : object with ``predict(obs, deterministic=True) -> (action, state)``
        e.g. a stable-baselines3 model; actions in [-1, 1]^dof ([-1, 1]^3 for a load scale).
    dof : int
        Number of generalized forces.
    scale : None, "default", "plant", plant dict, load dict or (dof,) array
        Physical size of a unit action, resolved by :func:`residual_scale`
        (``"plant"``, plant and load dicts need ``model``).
    obs_transform : callable, optional
        Applied to the env's observation (one or a batch) before
        ``policy.predict`` (e.g. the training run's
        :class:`cpmmc_gym.wrappers.ObservationScaler`).
    deterministic : bool
        Passed to ``policy.predict``.
    model : CPMMCModel, optional
        The env's model: the load and g of a ``"plant"`` scale.
    features : PolicyFeatures, optional
        Appended to the transformed observation
        (:class:`~cpmmc_gym.controllers.features.PolicyFeatures`), as in the
        training env :class:`training.vec_env.ResidualVecEnv`.
    """

    def __init__(self, base: Controller | None, policy, dof: int, scale=None, obs_transform=None, deterministic=True,
                 model=None, features=None):
        self.rule = ResidualRule(base, scale, model=model, dof=dof)
        self.rule.check_features(features)
        self.features = features
        self.base = base
        self.policy = policy
        self.dof = dof
        self.scale = self.rule.scale
        self.obs_transform = obs_transform
        self.deterministic = deterministic

    def begin_trial(self, trial: int, info=None, index: int = 0) -> None:
        self.rule.begin_trial(trial, info, index)

    def _policy_action(self, obs, info, index) -> np.ndarray:
        x = obs if self.obs_transform is None else self.obs_transform(obs)
        if self.features is not None:
            x = self.features.observe(x, info, index, self.rule.scales(np.atleast_1d(index)))
        action, _ = self.policy.predict(x, deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float64)

    def act(self, obs, info, index: int = 0) -> np.ndarray:
        a = self._policy_action(obs, info, index).reshape(self.rule.action_dim)
        return self.rule.torque(self.rule.base_torque(obs, info, index), a, index, info)

    def act_batch(self, obs, info, indices=None) -> np.ndarray:
        obs = np.asarray(obs)
        idx = np.arange(obs.shape[0]) if indices is None else np.asarray(indices)
        a = self._policy_action(obs, info, idx).reshape(obs.shape[0], self.rule.action_dim)
        return self.rule.torque(self.rule.base_torque_batch(obs, info, idx), a, idx, info)

    def end_trial(self, trial_log, index: int = 0) -> None:
        self.rule.end_trial(trial_log, index)
