"""The one registry of controllers by name: the benchmark, the evaluation and training build controllers here.

A controller spec is one of:

| spec | controller |
|---|---|
| ``pd`` | ``PDController.from_env(env, gains="plant")``, gravity feedforward, gains following each env's load |
| ``pd-paper`` | ``PDController.from_env(env, gains="paper")`` (eq. 99 gains) |
| ``ct`` | computed torque: ``PDController.from_env(env, feedforward="inverse_dynamics")`` on the nominal model |
| ``ilc`` | ``RobustILC.from_env(env, gains="plant")``, learning from trial 0 |
| ``ilc-paper`` | ``RobustILC.from_env(env, gains="paper")`` |
| ``ilc:PATH`` | ``RobustILC.load(PATH, ...)``: a saved memory, learning on from its trial |
| ``none`` | no controller (None): a residual policy acts alone |
| ``policy:DIR`` or a ``DIR`` holding ``policy.json`` | a trained residual policy (registered by ``cpmmc_gym.controllers.policy``; needs the ``rl`` extra) |
| ``package.module:ClassName`` | your own :class:`~cpmmc_gym.controllers.Controller` |

A user class is built as ``ClassName.from_env(env)`` if it has a
``from_env`` classmethod, otherwise as ``ClassName(env)``.  ``env`` is a
single env or a vector env (native or Gymnasium's); the controller serves
every env of it by index.  :func:`register_controller` adds a name.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from typing import Any, Callable

__all__ = ["register_controller", "controller_names", "make_controller", "load_class"]

#: name -> factory(env, argument, **options) -> Controller | None
_REGISTRY: dict[str, Callable[..., Any]] = {}


def register_controller(name: str, factory: Callable[..., Any], overwrite: bool = False) -> None:
    """Register ``factory(env, argument, **options)`` under ``name`` (``argument``: the text after ``name:``, or None)."""
    if not (isinstance(name, str) and name and ":" not in name and "=" not in name):
        raise ValueError(f"a controller name is a non-empty string without ':' or '=', got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"controller {name!r} is already registered (pass overwrite=True to replace it)")
    if not callable(factory):
        raise ValueError(f"factory of {name!r} must be callable")
    _REGISTRY[name] = factory


def controller_names() -> list[str]:
    """The registered names (the spec forms ``package.module:ClassName`` and ``DIR`` come on top)."""
    return sorted(_REGISTRY)


def load_class(path: str):
    """``"package.module:ClassName"`` -> the class (clear errors for a bad path)."""
    if ":" not in path:
        raise ValueError(f"a controller class is given as 'package.module:ClassName', got {path!r}")
    mod_name, _, cls_name = path.partition(":")
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ValueError(f"cannot import module {mod_name!r} of controller {path!r}: {exc}") from exc
    try:
        return getattr(mod, cls_name)
    except AttributeError:
        raise ValueError(f"module {mod_name!r} has no attribute {cls_name!r} (controller {path!r})") from None


def make_controller(spec: str, env, **options):
    """The controller of ``spec`` (table in the module docstring) for ``env`` (single or vector).

    ``options`` go to the factory (e.g. ``frozen=True`` for ``ilc:PATH``).
    """
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"a controller spec is a non-empty string, got {spec!r}")
    name, sep, argument = spec.partition(":")
    if name in _REGISTRY:
        return _REGISTRY[name](env, argument if sep else None, **options)
    if Path(spec).is_dir():
        if (Path(spec) / "policy.json").exists():
            return _REGISTRY["policy"](env, spec, **options)
        raise ValueError(f"controller {spec!r}: the directory has no policy.json (not a trained policy directory)")
    if sep and argument:
        cls = load_class(spec)
        factory = getattr(cls, "from_env", None)
        ctrl = factory(env, **options) if callable(factory) else cls(env, **options)
        if not callable(getattr(ctrl, "act", None)) and not callable(getattr(ctrl, "act_batch", None)):
            raise TypeError(f"{spec}: the constructed object has no act(obs, info) method")
        return ctrl
    if "/" in spec or os.sep in spec or spec.startswith("."):
        raise ValueError(f"controller {spec!r}: no such policy directory")
    raise ValueError(f"unknown controller {spec!r}: use one of {controller_names()}, NAME:ARG, a policy "
                     "directory or package.module:ClassName")


# ------------------------------------------------------------------ built-ins
def _no_argument(name: str, argument) -> None:
    if argument is not None:
        raise ValueError(f"controller {name!r} takes no ':ARG', got {name}:{argument}")


def _pd(gains: str, feedforward: str, name: str):
    def factory(env, argument=None, **options):
        from .pd import PDController

        _no_argument(name, argument)
        return PDController.from_env(env, gains=gains, feedforward=feedforward, **options)

    return factory


def _ilc(gains: str, name: str):
    def factory(env, argument=None, **options):
        from .base import EnvContext
        from .ilc import RobustILC

        if argument is None:
            return RobustILC.from_env(env, gains=gains, **options)
        if name != "ilc":
            raise ValueError(f"controller {name!r} takes no ':ARG'; load a memory with ilc:PATH")
        path = Path(argument)
        if not (path.is_file() or path.with_name(path.name + ".npz").is_file()):
            raise ValueError(f"ilc:PATH: no such RobustILC memory file {argument!r}")
        ctx = EnvContext(env)
        return RobustILC.load(path, ctx.model, ctx.layout, **options)

    return factory


def _none(env, argument=None, **options):
    _no_argument("none", argument)
    return None


register_controller("pd", _pd("plant", "gravity", "pd"))
register_controller("pd-paper", _pd("paper", "gravity", "pd-paper"))
register_controller("ct", _pd("plant", "inverse_dynamics", "ct"))
register_controller("ilc", _ilc("plant", "ilc"))
register_controller("ilc-paper", _ilc("paper", "ilc-paper"))
register_controller("none", _none)
# "policy" (policy:DIR) is registered by cpmmc_gym.controllers.policy.
