"""Residual policies: tau = base controller's tau + scale * policy(obs).

Two ways to size a unit residual action (``scale``):

* :func:`default_residual_scale` -- fixed numbers, the same for every load;
* :func:`plant_residual_scale` -- scaled to the plant: the winch entries are
  proportional to the payload's weight, so that one policy means the same
  *relative* correction for a 3 t and a 10 t load.  The plant-scaled PD's
  gains and gravity feedforward are proportional to the load in the same way
  (its closed-loop errors are the same for 3, 5, 7 and 10 t), so a residual
  sized like this makes the whole loop nearly independent of the mass.  This
  is what the training scripts use (``training/``).
"""

from __future__ import annotations

import numpy as np

from .base import Controller

__all__ = ["ResidualController", "default_residual_scale", "is_plant_scale", "plant_residual_scale", "residual_scale",
           "residual_torque"]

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
    return (isinstance(scale, str) and scale == "plant") or isinstance(scale, dict)


def residual_scale(scale, model=None, *, dof: int | None = None, payload_mass=None) -> np.ndarray:
    """Resolve a ``scale`` argument (the one resolver of the residual wrapper, controller and vector env).

    None or ``"default"``: :func:`default_residual_scale`; ``"plant"``:
    :func:`plant_residual_scale`; a dict ``{"kind": "plant", "slewing": ...,
    "winch_fraction": ...}``: :func:`plant_residual_scale` with those
    entries; an array: broadcast to (dof,), finite and >= 0.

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
    if isinstance(scale, dict):
        spec = dict(scale)
        if spec.pop("kind", "plant") != "plant" or not set(spec) <= {"slewing", "winch_fraction"}:
            raise ValueError(f"a scale dict is {{'kind': 'plant', 'slewing': N m, 'winch_fraction': -}}, got {scale!r}")
    elif isinstance(scale, str) and scale == "plant":
        spec = {}
    elif scale is None or (isinstance(scale, str) and scale == "default"):
        return default_residual_scale(dof)
    elif isinstance(scale, str):
        raise ValueError(f"scale must be 'default', 'plant', a plant dict or an array of shape ({dof},), got {scale!r}")
    else:
        s = np.broadcast_to(np.asarray(scale, dtype=float), (dof,)).copy()
        if not (np.isfinite(s).all() and (s >= 0).all()):
            raise ValueError("scale must be finite and >= 0 [N m, N]")
        return s
    if model is None:
        raise ValueError(f"scale {scale!r} depends on the load: residual_scale needs the model")
    return plant_residual_scale(model, dof=dof, payload_mass=payload_mass, **spec)


def residual_torque(base_tau: np.ndarray, action: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """tau = base_tau + scale * clip(action, -1, 1) (the one residual combination rule).

    Works on one action (dof,) or a batch (N, dof) alike.
    """
    a = np.asarray(action, dtype=np.float64)
    if a.shape[-1:] != np.shape(scale)[-1:] or a.ndim < np.ndim(scale):
        raise ValueError(f"residual action must have shape {np.shape(scale)}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("residual action must be finite")
    return base_tau + scale * np.clip(a, -1.0, 1.0)


class ResidualController(Controller):
    """A base controller plus a learned residual.

    Parameters
    ----------
    base : Controller or None
        PD, ILC, ... (None: the policy acts alone, tau = scale * action).
    policy : object with ``predict(obs, deterministic=True) -> (action, state)``
        e.g. a stable-baselines3 model; actions in [-1, 1]^dof.
    dof : int
        Number of generalized forces.
    scale : None, "default", "plant", plant dict or (dof,) array
        Physical size of a unit action, resolved by :func:`residual_scale`
        (``"plant"`` and plant dicts need ``model``).
    obs_transform : callable, optional
        Applied to the env's observation before ``policy.predict`` (e.g. the
        training run's :class:`cpmmc_gym.wrappers.ObservationScaler`).
    deterministic : bool
        Passed to ``policy.predict``.
    model : CPMMCModel, optional
        The env's model: the load and g of a ``"plant"`` scale.
    """

    def __init__(self, base: Controller | None, policy, dof: int, scale=None, obs_transform=None, deterministic=True,
                 model=None):
        self.base = base
        self.policy = policy
        self.dof = dof
        if model is not None and model.dof != dof:
            raise ValueError(f"model has {model.dof} inputs, dof is {dof}")
        self.scale = residual_scale(scale, model, dof=dof)
        self.obs_transform = obs_transform
        self.deterministic = deterministic

    def begin_trial(self, trial: int) -> None:
        if self.base is not None:
            self.base.begin_trial(trial)

    def act(self, obs, info) -> np.ndarray:
        base_tau = self.base.act(obs, info) if self.base is not None else np.zeros(self.dof)
        x = obs if self.obs_transform is None else self.obs_transform(obs)
        action, _ = self.policy.predict(x, deterministic=self.deterministic)
        return residual_torque(base_tau, np.asarray(action, dtype=float).reshape(self.dof), self.scale)

    def end_trial(self, trial_log: dict) -> None:
        if self.base is not None:
            self.base.end_trial(trial_log)
