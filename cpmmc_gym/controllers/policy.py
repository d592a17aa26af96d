"""Trained residual policies as controllers: a policy directory (``model.zip`` + ``policy.json``) to a
:class:`~cpmmc_gym.controllers.residual.ResidualController` for any CPMMC env, single or vector.

The registry's ``policy:DIR`` spec lands here.  stable-baselines3 (the ``rl``
extra) is imported only when a policy is loaded, so ``import cpmmc_gym``
stays light.  ``training`` re-exports :func:`load_controller`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .base import EnvContext
from .features import PolicyFeatures
from .observation import ObservationScaler
from .registry import make_controller, register_controller
from .residual import ResidualController

__all__ = ["ALGORITHMS", "POLICY_ENV_ARGUMENTS", "policy_env_kwargs", "base_spec", "save_policy", "load_policy", "build_residual_controller", "load_controller",
           "load_residual_controller"]

#: The stable-baselines3 algorithms a policy directory may hold.
ALGORITHMS = ("sac", "td3", "ppo")


def base_spec(config: dict) -> str:
    """The registry spec of a policy's base from its ``policy.json`` (older files: ``base`` + ``ilc_memory``)."""
    base = config.get("base", "pd")
    if base == "ilc":
        path = config.get("ilc_memory")
        if not path:
            raise ValueError("base 'ilc' needs an ILC memory file (--ilc-memory PATH, written by RobustILC.save)")
        return f"ilc:{path}"
    return base


def _algo_class(name: str):
    from stable_baselines3 import PPO, SAC, TD3

    try:
        return {"sac": SAC, "td3": TD3, "ppo": PPO}[name.lower()]
    except KeyError:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {name!r}") from None


def save_policy(directory: str | os.PathLike, model, config: dict, name: str = "model") -> Path:
    """Write ``<directory>/<name>.zip`` (SB3) and ``<directory>/policy.json`` (how to rebuild the controller).

    ``config`` must hold ``algorithm``, ``base``, ``scale`` and
    ``obs_scaler`` (:meth:`ObservationScaler.to_dict`); the rest (command,
    seed, training time...) is kept for the record.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    model.save(d / f"{name}.zip")
    cfg = dict(config)
    cfg["model_file"] = f"{name}.zip"
    with open(d / "policy.json", "w") as f:
        json.dump(cfg, f, indent=2, default=_json_default)
    return d


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


def load_policy(path: str | os.PathLike, model_file: str | None = None):
    """(SB3 model, config) from a directory written by :func:`save_policy` (or its ``.zip`` inside it)."""
    p = Path(path)
    if p.suffix == ".zip":
        model_file = model_file or p.name
        p = p.parent
    if not p.is_dir():
        raise FileNotFoundError(f"no such policy directory {str(p)!r}")
    cfg_file = p / "policy.json"
    if not cfg_file.exists():
        raise FileNotFoundError(f"{cfg_file} not found: a policy is a directory written by training.train_residual")
    try:
        with open(cfg_file) as f:
            cfg = json.load(f)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{cfg_file} is not valid JSON ({exc}): the policy file is truncated or corrupt") from None
    missing = [key for key in ("algorithm", "base") if key not in cfg]
    if not isinstance(cfg, dict) or missing:
        raise ValueError(f"{cfg_file} is not a policy.json of training.train_residual (missing {missing})")
    algo = _algo_class(cfg["algorithm"])
    zip_file = p / (model_file or cfg.get("model_file", "model.zip"))
    if not zip_file.exists():
        raise FileNotFoundError(f"{zip_file} not found (policy directory {str(p)!r})")
    model = algo.load(zip_file, device="cpu")
    return model, cfg


#: the env arguments a policy's observation and plant depend on: an env it runs in must be built with them
POLICY_ENV_ARGUMENTS = ("reference_preview", "cable", "rope_stiffness", "rope_damping", "winch_mass", "luffing")


def policy_env_kwargs(config: dict) -> dict:
    """The env arguments of :data:`POLICY_ENV_ARGUMENTS` a policy was trained with (its ``policy.json``)."""
    kw = config.get("env_kwargs") or {}
    out = {k: kw[k] for k in POLICY_ENV_ARGUMENTS if kw.get(k) is not None}
    if "reference_preview" in out:
        out["reference_preview"] = tuple(int(h) for h in out["reference_preview"])
    return out


def build_residual_controller(policy, config: dict, env, base: str | None = None) -> ResidualController:
    """The :class:`ResidualController` of ``policy`` (an SB3 model) trained with ``config`` (``policy.json``), for ``env``.

    Base, residual scale and observation normalisation as in training: the
    base is rebuilt by the controller registry for this env (single or
    vector; ``base`` overrides the recorded spec, e.g. another ILC memory),
    a ``"plant"`` scale follows each env's load, the observation scaler
    is the stored one, and the ``policy_features`` it was trained with are
    appended (:class:`~cpmmc_gym.controllers.features.PolicyFeatures`).
    The base is frozen, as in training.
    """
    cfg = config
    ctx = EnvContext(env)
    spec = base or base_spec(cfg)
    options = {"frozen": True} if spec.startswith("ilc:") else {}
    base_ctrl = make_controller(spec, env, **options)
    scaler = ObservationScaler.from_dict(cfg["obs_scaler"]) if cfg.get("obs_scaler") else None
    features = PolicyFeatures(cfg["policy_features"], ctx.model) if cfg.get("policy_features") else None
    n_obs = int(policy.observation_space.shape[0])
    n_env = int(np.asarray(env.unwrapped.single_observation_space.shape if hasattr(env.unwrapped, "single_observation_space")
                           else env.unwrapped.observation_space.shape)[-1])
    n_features = 0 if features is None else features.size
    if n_obs != n_env + n_features:
        raise ValueError(
            f"the policy observes {n_obs} entries but the env gives {n_env} (+ {n_features} of the policy's "
            f"features): build the env with the policy's arguments {policy_env_kwargs(cfg)} "
            "(cpmmc_gym.controllers.policy.policy_env_kwargs)")
    ctrl = ResidualController(base_ctrl, policy, ctx.dof, scale=cfg.get("scale", "plant"), obs_transform=scaler,
                              model=ctx.model, features=features)
    act_shape = getattr(getattr(policy, "action_space", None), "shape", None)
    if act_shape is not None and tuple(act_shape) != (ctrl.rule.action_dim,):
        raise ValueError(f"the policy acts in {tuple(act_shape)} but its scale {cfg.get('scale', 'plant')!r} on this "
                         f"env takes actions of shape ({ctrl.rule.action_dim},)")
    if hasattr(base_ctrl, "frozen"):
        base_ctrl.frozen = True
    ctrl.rule.freeze_base = True
    ctrl.config = cfg
    return ctrl


def load_controller(policy_dir, env, model_file: str | None = None, base: str | None = None) -> ResidualController:
    """The controller of a trained policy directory for ``env`` (single or vector): :func:`load_policy` +
    :func:`build_residual_controller`.

    This is the documented loader (``from training import load_controller``, or the registry's
    ``make_controller("policy:DIR", env)``).
    """
    model, cfg = load_policy(policy_dir, model_file)
    return build_residual_controller(model, cfg, env, base=base)


#: Former name of :func:`load_controller`.
load_residual_controller = load_controller


def _policy_factory(env, argument=None, **options):
    """The registry's ``policy:DIR``."""
    if argument is None:
        raise ValueError("policy:DIR needs the policy directory")
    if not Path(argument).is_dir():
        raise ValueError(f"policy:DIR: no such policy directory {argument!r}")
    return load_controller(argument, env, **options)


register_controller("policy", _policy_factory)
