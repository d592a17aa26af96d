"""Shared pieces of the training and evaluation scripts.

* :data:`TRAIN_ENV_DEFAULTS`, :data:`EVAL_ENV_DEFAULTS` -- env arguments;
* :func:`make_base` -- the residual's base controller (``pd``, ``ilc``, ``none``);
* :func:`make_train_env` -- the vectorised training env (native or SB3's);
* :func:`save_policy` / :func:`load_policy` / :func:`load_residual_controller`
  (:func:`build_residual_controller`) -- a trained policy is a directory
  ``model.zip`` + ``policy.json``;
* :func:`evaluate_controller` -- one deterministic trial, its metrics.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.controllers.pd import PDController
from cpmmc_gym.controllers.residual import ResidualController
from cpmmc_gym.runner import run_trial
from cpmmc_gym.wrappers import ObservationScaler, ResidualActionWrapper, ScaledObservation

__all__ = [
    "ALGORITHMS",
    "TRAIN_ENV_DEFAULTS",
    "EVAL_ENV_DEFAULTS",
    "PAPER_MASSES",
    "make_base",
    "make_train_env",
    "save_policy",
    "load_policy",
    "load_residual_controller",
    "build_residual_controller",
    "training_obs_scaler",
    "make_eval_env",
    "evaluate_controller",
    "set_threads",
]

ALGORITHMS = ("sac", "td3", "ppo")

#: Env arguments during training.  Slack ends the episode (the lost future
#: reward is the signal not to let a cable go slack), and so does a load error
#: above 1 m (a diverging episode teaches nothing after that).
TRAIN_ENV_DEFAULTS: dict[str, Any] = {"terminate_on_slack": True, "max_load_error": 1.0}

#: Env arguments of every evaluation: the paper's trial, run to its end even
#: when a cable goes slack, so that slack steps are counted, not hidden.
EVAL_ENV_DEFAULTS: dict[str, Any] = {"terminate_on_slack": False}

#: Payloads of the evaluation sweep [kg] (MODEL.md s. 2, 8 and a 5 t midpoint).
PAPER_MASSES = (3000.0, 5000.0, 7000.0, 10000.0)


def set_threads(torch_threads: int | None = 1, numba_threads: int | None = 1) -> None:
    """Pin torch's and numba's thread pools.

    On a small shared machine one thread each is fastest: the batched numba
    kernel with 2 threads on 2 busy cores ran 5-10x *slower* than with one
    (measured, see ``results/training/README.md``), and torch's intra-op
    threads compete with it.
    """
    if numba_threads:
        import numba

        numba.set_num_threads(min(int(numba_threads), numba.config.NUMBA_NUM_THREADS))
    if torch_threads:
        import torch

        torch.set_num_threads(int(torch_threads))


# ------------------------------------------------------------------ bases
def make_base(kind: str, env, ilc_path: str | os.PathLike | None = None, gains: str = "plant"):
    """The base controller of a residual policy on ``env``.

    Parameters
    ----------
    kind : {"pd", "ilc", "none"}
        ``"pd"``: ``PDController.from_env(env, gains)`` (gravity
        feedforward); ``"ilc"``: a :class:`~cpmmc_gym.controllers.ilc.RobustILC`
        memory loaded from ``ilc_path`` and frozen (it replays what it
        learnt, it does not learn on); ``"none"``: no base (returns None).
    """
    if kind == "pd":
        return PDController.from_env(env, gains=gains)
    if kind == "none":
        return None
    if kind == "ilc":
        if ilc_path is None:
            raise ValueError("base 'ilc' needs --ilc-memory PATH (a file written by RobustILC.save)")
        from cpmmc_gym.controllers.ilc import RobustILC

        u = env.unwrapped
        return RobustILC.load(ilc_path, u.model, u.observation_structure, frozen=True)
    raise ValueError(f"base must be 'pd', 'ilc' or 'none', got {kind!r}")


class ShapedReward(gym.Wrapper):
    """The training reward of :func:`training.vec_env.shaping_penalty` on one env (twin of ``ResidualVecEnv``'s)."""

    def __init__(self, env, slack_penalty: float = 0.0, margin_penalty: float = 0.0, tension_margin: float = 0.1):
        super().__init__(env)
        self.slack_penalty = float(slack_penalty)
        self.margin_penalty = float(margin_penalty)
        self.tension_margin = float(tension_margin)

    def step(self, action):
        from .vec_env import shaping_penalty

        obs, r, term, trunc, info = self.env.step(action)
        pen = shaping_penalty(info.get("cost", 0.0), np.min(info["cable_tensions"]),
                              self.env.unwrapped.model.payload_mass, self.slack_penalty, self.margin_penalty,
                              self.tension_margin, g=self.env.unwrapped.model.params.gravity)
        return obs, float(r - pen), term, trunc, info


class _EpisodeStats(gym.Wrapper):
    """Adds ``info["episode"]`` (as :class:`training.vec_env.ResidualVecEnv` does) at the end of an episode."""

    def reset(self, **kw):
        self._r, self._l, self._slack, self._max_err = 0.0, 0, 0, 0.0
        return self.env.reset(**kw)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self._r += float(r)
        self._l += 1
        self._slack += int(info.get("cost", 0.0) > 0)
        e = info.get("load_error", np.nan)
        if np.isfinite(e):
            self._max_err = max(self._max_err, float(e))
        if term or trunc:
            info["episode"] = {
                "r": self._r, "l": self._l, "max_load_error": self._max_err, "slack_steps": self._slack,
                "payload_mass": float(self.env.unwrapped.model.payload_mass),
                "termination_reason": info.get("termination_reason"),
            }
        return obs, r, term, trunc, info


def _single_env_factory(rank: int, base: str, ilc_path, scale, mass, mass_range, seed, env_kwargs, shaping):
    def make():
        m = mass
        if mass_range is not None:
            # SB3's vec envs cannot redraw the mass at reset; each env gets its own fixed draw.
            m = float(np.random.default_rng(None if seed is None else seed + 7919 * rank).uniform(*mass_range))
        # no trial log: the base is frozen (its end_trial, the log's only reader, is never called)
        env = gym.make("CPMMC-v0", payload_mass=m, record_log=False, **env_kwargs)
        env = ResidualActionWrapper(env, make_base(base, env, ilc_path), scale=scale, freeze_base=True)
        env = ShapedReward(env, **shaping)
        env = _EpisodeStats(env)
        return ScaledObservation(env)

    return make


def make_train_env(
    vec: str = "native",
    n_envs: int = 8,
    base: str = "pd",
    ilc_path=None,
    scale="plant",
    payload_mass: float = 3000.0,
    payload_mass_range: tuple[float, float] | None = None,
    seed: int | None = 0,
    slack_penalty: float = 0.0,
    env_kwargs: dict | None = None,
    margin_penalty: float = 0.0,
    tension_margin: float = 0.1,
):
    """The vectorised residual training env, observations normalised by :class:`ObservationScaler`.

    ``vec="native"``: :class:`training.vec_env.ResidualVecEnv` on the batched
    ``CPMMCVectorEnv`` (the load redrawn from ``payload_mass_range`` at every
    reset); ``"dummy"`` / ``"subproc"``: SB3's ``DummyVecEnv`` /
    ``SubprocVecEnv`` of single ``CPMMC-v0`` envs in a
    :class:`ResidualActionWrapper` (with a range, each env keeps one draw).
    The ILC base is only available through ``dummy``/``subproc`` with the
    env's exact ``info``, or natively through a per-env controller.
    """
    kw = dict(TRAIN_ENV_DEFAULTS)
    kw.update(env_kwargs or {})
    if vec == "native":
        from .vec_env import ResidualVecEnv

        if base == "ilc":
            ilc_base = _ilc_factory(ilc_path, kw)
            b = ilc_base
        else:
            b = base
        mass_kw = {"payload_mass_range": tuple(payload_mass_range)} if payload_mass_range else {}
        return ResidualVecEnv(n_envs, base=b, scale=scale, obs_scaler="physical", slack_penalty=slack_penalty,
                              margin_penalty=margin_penalty, tension_margin=tension_margin,
                              seed=seed, payload_mass=payload_mass, **mass_kw, **kw)
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    shaping = dict(slack_penalty=slack_penalty, margin_penalty=margin_penalty, tension_margin=tension_margin)
    fns = [_single_env_factory(i, base, ilc_path, scale, payload_mass, payload_mass_range, seed, kw, shaping)
           for i in range(n_envs)]
    if vec == "dummy":
        venv = DummyVecEnv(fns)
    elif vec == "subproc":
        venv = SubprocVecEnv(fns, start_method="fork")
    else:
        raise ValueError(f"vec must be 'native', 'dummy' or 'subproc', got {vec!r}")
    venv.seed(seed)
    return venv


def _ilc_factory(ilc_path, env_kwargs):
    """factory(mass) -> frozen RobustILC for :class:`~training.vec_env.PerEnvBase`."""
    if ilc_path is None:
        raise ValueError("base 'ilc' needs --ilc-memory PATH (a file written by RobustILC.save)")
    from cpmmc_gym.controllers.ilc import RobustILC

    def factory(mass):
        env = gym.make("CPMMC-v0", payload_mass=mass, record_log=False, **env_kwargs)
        u = env.unwrapped
        return RobustILC.load(ilc_path, u.model, u.observation_structure, frozen=True)

    return factory


# --------------------------------------------------------- policy files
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
    cfg_file = p / "policy.json"
    if not cfg_file.exists():
        raise FileNotFoundError(f"{cfg_file} not found: a policy is a directory written by training.train_residual")
    with open(cfg_file) as f:
        cfg = json.load(f)
    algo = _algo_class(cfg["algorithm"])
    model = algo.load(p / (model_file or cfg.get("model_file", "model.zip")), device="cpu")
    return model, cfg


def build_residual_controller(policy, config: dict, env, ilc_path=None) -> ResidualController:
    """The :class:`ResidualController` of ``policy`` (an SB3 model) trained with ``config`` (``policy.json``), for ``env``.

    Base, residual scale and observation normalisation as in training: the
    base is rebuilt for this env (``ilc_path`` overrides the ILC memory file
    recorded at training), a ``"plant"`` scale is resolved for *this* env's
    load, and the observation scaler is the stored one.
    """
    cfg = config
    u = env.unwrapped
    base = make_base(cfg["base"], env, ilc_path or cfg.get("ilc_memory"), gains=cfg.get("gains", "plant"))
    scaler = ObservationScaler.from_dict(cfg["obs_scaler"]) if cfg.get("obs_scaler") else None
    ctrl = ResidualController(base, policy, u.model.dof, scale=cfg.get("scale", "plant"), obs_transform=scaler,
                              model=u.model)
    ctrl.config = cfg
    return ctrl


def load_residual_controller(path, env, model_file: str | None = None, ilc_path=None) -> ResidualController:
    """A :class:`ResidualController` for ``env`` from a saved policy (:func:`load_policy` + :func:`build_residual_controller`)."""
    model, cfg = load_policy(path, model_file)
    return build_residual_controller(model, cfg, env, ilc_path=ilc_path)


def training_obs_scaler(venv) -> ObservationScaler:
    """The :class:`ObservationScaler` the agent of :func:`make_train_env`'s ``venv`` sees (saved in ``policy.json``)."""
    scaler = getattr(venv, "obs_scaler", None)  # native ResidualVecEnv
    if scaler is None:
        scaler = venv.get_attr("scaler", [0])[0]  # ScaledObservation of an SB3 vec env's first env
    if not isinstance(scaler, ObservationScaler):
        raise TypeError(f"the training env has no ObservationScaler (got {type(scaler).__name__})")
    return scaler


# ------------------------------------------------------------ evaluation
def make_eval_env(payload_mass: float = 3000.0, env_kwargs: dict | None = None):
    """A ``CPMMC-v0`` env with :data:`EVAL_ENV_DEFAULTS` (updated by ``env_kwargs``)."""
    kw = dict(EVAL_ENV_DEFAULTS)
    kw.update(env_kwargs or {})
    return gym.make("CPMMC-v0", payload_mass=payload_mass, **kw)


def evaluate_controller(controller, payload_mass: float = 3000.0, seed: int = 0, env_kwargs: dict | None = None,
                        options: dict | None = None, env=None):
    """One deterministic trial (the paper's, by default) of ``controller``; the :class:`~cpmmc_gym.runner.TrialResult`.

    ``env``: run on this env (the one ``controller`` was built for; left
    open) instead of a fresh :func:`make_eval_env` (``payload_mass``,
    ``env_kwargs``; closed after the trial).
    """
    if env is not None:
        return run_trial(env, controller, seed=seed, options=options)
    env = make_eval_env(payload_mass, env_kwargs)
    try:
        return run_trial(env, controller, seed=seed, options=options)
    finally:
        env.close()

