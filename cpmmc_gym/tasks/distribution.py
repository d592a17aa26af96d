"""The training distribution of tasks: seeded, documented ranges, every sample feasible (docs/model.md s. 12.4).

:class:`TaskDistribution` is a frozen dataclass of ranges over every field of
a :class:`~cpmmc_gym.tasks.Task`. :meth:`TaskDistribution.sample` draws from
a ``numpy.random.Generator``, rejects the infeasible draws
(:func:`~cpmmc_gym.tasks.check_feasibility`) and draws again, up to
``max_tries`` times; then it raises a ``ValueError`` naming the distribution
parameter most responsible. The distribution of the returned tasks is
therefore the ranges' product distribution *conditioned on feasibility*.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, fields, replace
from typing import Any, Iterable

import numpy as np

from ..params import CPMMCParams
from ._checks import check_integer, check_number, check_probability, check_range, log_uniform, uniform
from .feasibility import CONTROL_DT, TENSION_MARGIN, as_nominals, check_feasibility
from .paths import HelixFamily, LiftFamily
from .task import PHYSICAL_BOUNDS, DisturbanceSpec, ModelError, Task

__all__ = ["TaskDistribution"]

#: ranges sampled uniform in log (ratios and the rope stiffness); every other range is uniform
_LOG_UNIFORM = ("payload_mass_ratio", "boom_mass_ratio", "turret_inertia_ratio", "rope_stiffness")
#: decimals to which each sampled value is rounded (exact short decimals in JSON)
_DECIMALS = {
    "duration": 2, "payload_mass": 0, "amplitude_scale": 3, "frequency_scale": 3, "phase": 4,
    "noise_std_slewing": 1, "noise_std_cable": 1, "observation_noise_std": 6,
    "payload_mass_ratio": 3, "boom_mass_ratio": 3, "turret_inertia_ratio": 3,
    "slewing_coulomb_friction": 1, "slewing_viscous_friction": 1, "winch_coulomb_friction": 1,
    "winch_viscous_friction": 1, "slewing_lag": 3, "winch_lag": 3, "cylinder_lag": 3, "rope_stiffness": -4,
}
_DISTURBANCE_FIELDS = ("amplitude_scale", "frequency_scale", "phase", "noise_std_slewing", "noise_std_cable")
_MODEL_ERROR_FIELDS = ("payload_mass_ratio", "boom_mass_ratio", "turret_inertia_ratio", "slewing_coulomb_friction",
                       "slewing_viscous_friction", "winch_coulomb_friction", "winch_viscous_friction",
                       "slewing_lag", "winch_lag", "cylinder_lag")
#: the ranges of scalar task fields, in the order they are drawn
_RANGE_FIELDS = ("duration", "payload_mass") + _DISTURBANCE_FIELDS + ("observation_noise_std",) + _MODEL_ERROR_FIELDS
#: draws per feasibility probe when looking for the parameter responsible for a failure
_PROBE_TRIES = 16


@dataclass(frozen=True)
class TaskDistribution:
    """Ranges over every field of a :class:`~cpmmc_gym.tasks.Task`; the default is the ``train`` suite.

    Every range is ``(low, high)``; ``low == high`` fixes the value. Ranges of
    ratios (and of ``rope_stiffness``) are sampled uniformly in log, the rest
    uniformly. Each range must lie within :data:`~cpmmc_gym.tasks.PHYSICAL_BOUNDS`.
    The reasons for every default are in docs/model.md s. 12.4.

    Parameters
    ----------
    helix, lift : HelixFamily, LiftFamily
        The path families.
    helix_probability : float
        Probability of a helix; otherwise a lift. Default 0.5.
    duration : (float, float)
        Trial length [s], on the 10 ms grid. Default (3, 6): the paper's 4 s inside.
    payload_mass : (float, float)
        Nominal payload [kg]. Default (2000, 10000): the paper's 3, 7 and 10 t inside.
    amplitude_scale, frequency_scale, phase : (float, float)
        Of eq. 98 (:class:`~cpmmc_gym.tasks.DisturbanceSpec`). Defaults (0, 10),
        (0.2, 1.5), (0, 2 pi).
    noise_std_slewing, noise_std_cable : (float, float)
        Disturbance noise std [N m], [N]. Defaults (0, 400), (0, 200): up to twice eq. 98's amplitudes.
    observation_noise_std : (float, float)
        Default (0, 0.002).
    payload_mass_ratio, boom_mass_ratio, turret_inertia_ratio : (float, float)
        True / nominal. Defaults (1/1.4, 1.4), (0.8, 1.25), (0.5, 2.0).
    slewing_coulomb_friction, slewing_viscous_friction : (float, float)
        [N m], [N m s/rad]. Defaults (0, 1000), (0, 2000).
    winch_coulomb_friction, winch_viscous_friction : (float, float)
        [N], [N s/m]. Defaults (0, 1000), (0, 500).
    slewing_lag, winch_lag, cylinder_lag : (float, float)
        First-order actuator time constants [s]. Defaults (0, 0.1) each.
    rope_stiffness : (float, float) or None
        ``EA`` [N] of the elastic plant; None (default): rigid cables.
    tension_margin : float
        Feasibility margin, fraction of ``m g / 3`` (default :data:`~cpmmc_gym.tasks.TENSION_MARGIN`).
    max_tries : int
        Draws before :meth:`sample` gives up. Default 200: the default
        distribution accepts most draws, so 200 failures in a row mean the
        ranges, not bad luck, are at fault.
    """

    helix: HelixFamily = field(default_factory=HelixFamily)
    lift: LiftFamily = field(default_factory=LiftFamily)
    helix_probability: float = 0.5
    duration: tuple[float, float] = (3.0, 6.0)
    payload_mass: tuple[float, float] = (2000.0, 10000.0)
    amplitude_scale: tuple[float, float] = (0.0, 10.0)
    frequency_scale: tuple[float, float] = (0.2, 1.5)
    phase: tuple[float, float] = (0.0, 2.0 * math.pi)
    noise_std_slewing: tuple[float, float] = (0.0, 400.0)
    noise_std_cable: tuple[float, float] = (0.0, 200.0)
    observation_noise_std: tuple[float, float] = (0.0, 0.002)
    payload_mass_ratio: tuple[float, float] = (round(1.0 / 1.4, 6), 1.4)
    boom_mass_ratio: tuple[float, float] = (0.8, 1.25)
    turret_inertia_ratio: tuple[float, float] = (0.5, 2.0)
    slewing_coulomb_friction: tuple[float, float] = (0.0, 1000.0)
    slewing_viscous_friction: tuple[float, float] = (0.0, 2000.0)
    winch_coulomb_friction: tuple[float, float] = (0.0, 1000.0)
    winch_viscous_friction: tuple[float, float] = (0.0, 500.0)
    slewing_lag: tuple[float, float] = (0.0, 0.1)
    winch_lag: tuple[float, float] = (0.0, 0.1)
    cylinder_lag: tuple[float, float] = (0.0, 0.1)
    rope_stiffness: tuple[float, float] | None = None
    tension_margin: float = TENSION_MARGIN
    max_tries: int = 200

    def __post_init__(self) -> None:
        o = "TaskDistribution"
        if not isinstance(self.helix, HelixFamily):
            raise ValueError(f"{o}.helix must be a HelixFamily, got {type(self.helix).__name__}")
        if not isinstance(self.lift, LiftFamily):
            raise ValueError(f"{o}.lift must be a LiftFamily, got {type(self.lift).__name__}")
        object.__setattr__(self, "helix_probability", check_probability(o, "helix_probability",
                                                                        self.helix_probability))
        for name in _RANGE_FIELDS + (("rope_stiffness",) if self.rope_stiffness is not None else ()):
            lo, hi, unit = PHYSICAL_BOUNDS[name]
            object.__setattr__(self, name, check_range(o, name, getattr(self, name), lo, hi, unit,
                                                       low_open=name in ("duration", "frequency_scale")))
        object.__setattr__(self, "tension_margin", check_number(o, "tension_margin", self.tension_margin, 0.0, 0.99))
        object.__setattr__(self, "max_tries", check_integer(o, "max_tries", self.max_tries, 1, 10**6))

    # ------------------------------------------------------------------ sampling
    def draw(self, rng: np.random.Generator, params: CPMMCParams | None = None) -> Task:
        """One draw from the ranges, **not** checked for feasibility (use :meth:`sample`).

        ``params`` gives the cranes' geometry (the centroid the paths are placed about); default Table 1.
        """
        v = {}
        for name in _RANGE_FIELDS:
            draw = log_uniform if name in _LOG_UNIFORM else uniform
            v[name] = draw(rng, getattr(self, name), _DECIMALS[name])
        seed = int(rng.integers(0, 2**31))
        stiffness = None
        if self.rope_stiffness is not None:
            stiffness = log_uniform(rng, self.rope_stiffness, _DECIMALS["rope_stiffness"])
        family = self.helix if float(rng.random()) < self.helix_probability else self.lift
        path = family.sample(rng, v["duration"], params)
        return Task(
            path=path,
            duration=v["duration"],
            payload_mass=v["payload_mass"],
            disturbance=DisturbanceSpec(**{k: v[k] for k in _DISTURBANCE_FIELDS}, noise_seed=seed),
            observation_noise_std=v["observation_noise_std"],
            model_error=ModelError(**{k: v[k] for k in _MODEL_ERROR_FIELDS}, rope_stiffness=stiffness),
        )

    def sample(self, rng: np.random.Generator,
               nominal: CPMMCParams | Iterable[CPMMCParams] | None = None) -> Task:
        """A feasible task: draw, check on the 10 ms grid, redraw if infeasible.

        Parameters
        ----------
        rng : numpy.random.Generator
            The only source of randomness (the env's ``np_random``).
        nominal : CPMMCParams or sequence of them, optional
            Nominal parameters the task must be feasible for (the env's
            ``params``); default both standard luffing variants.

        Raises
        ------
        ValueError
            No feasible draw in ``max_tries``: the message names the
            distribution parameter most responsible, i.e. the one whose
            default range restores feasibility best (or says that even the
            default ranges fail for these nominal parameters).
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        nominals = as_nominals(nominal)
        reasons: Counter[str] = Counter()
        example = ""
        for _ in range(self.max_tries):
            task = self.draw(rng, nominals[0])
            result = check_feasibility(task, nominals, self.tension_margin, CONTROL_DT)
            if result.feasible:
                return task
            reasons[result.reason] += 1
            example = example or result.message
        raise ValueError(self._failure_message(nominals, reasons, example))

    def _accepts(self, nominals, tries: int) -> int:
        """How many of ``tries`` draws (fixed seed) are feasible."""
        rng = np.random.default_rng(0)
        return sum(check_feasibility(self.draw(rng, nominals[0]), nominals, self.tension_margin, CONTROL_DT).feasible
                   for _ in range(tries))

    def _failure_message(self, nominals, reasons: Counter, example: str) -> str:
        counts = ", ".join(f"{n} {r}" for r, n in reasons.most_common())
        head = f"TaskDistribution: no feasible task in max_tries = {self.max_tries} draws ({counts}; first: {example})"
        differing = _differing_fields(self, TaskDistribution())
        scores = {}
        for name in differing:
            try:
                scores[name] = _reset_field(self, name)._accepts(nominals, _PROBE_TRIES)
            except ValueError:
                scores[name] = 0
        if scores and max(scores.values()) > 0:
            best = max(scores, key=lambda k: scores[k])
            value = _get_field(self, best)
            default = _get_field(TaskDistribution(), best)
            return (f"{head}. The parameter most responsible is TaskDistribution.{best} = {value!r}: with its "
                    f"default {default!r}, {scores[best]} of {_PROBE_TRIES} draws are feasible")
        if differing and TaskDistribution()._accepts(nominals, _PROBE_TRIES) > 0:
            return (f"{head}. No single parameter is responsible; together the non-default parameters "
                    f"{['TaskDistribution.' + n for n in differing]} make every draw infeasible")
        return (f"{head}. Even the default ranges give no feasible task for these nominal parameters: the "
                f"parameter responsible is the nominal CPMMCParams, not the distribution")

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (ranges as lists); :meth:`from_dict` inverts it."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (HelixFamily, LiftFamily)):
                value = value.to_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "TaskDistribution":
        """The distribution of a :meth:`to_dict` dict (ValueError naming an unknown key)."""
        if not isinstance(data, dict):
            raise ValueError(f"a task distribution must be a dict, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown TaskDistribution keys {sorted(unknown)}; known: {sorted(names)}")
        values = {}
        for key, value in data.items():
            if key in ("helix", "lift"):
                family = HelixFamily if key == "helix" else LiftFamily
                allowed = {f.name for f in fields(family)}
                if not isinstance(value, dict) or set(value) - allowed:
                    raise ValueError(f"TaskDistribution.{key} must be a dict with keys among {sorted(allowed)}")
                value = family(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in value.items()})
            elif isinstance(value, list):
                value = tuple(value)
            values[key] = value
        return cls(**values)


# ---------------------------------------------------------------- field paths ("helix.radius")
def _leaf_names(obj) -> list[str]:
    out = []
    for f in fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, (HelixFamily, LiftFamily)):
            out += [f"{f.name}.{g.name}" for g in fields(value)]
        elif f.name != "max_tries":
            out.append(f.name)
    return out


def _get_field(obj, name: str):
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def _differing_fields(obj: TaskDistribution, reference: TaskDistribution) -> list[str]:
    return [n for n in _leaf_names(obj) if _get_field(obj, n) != _get_field(reference, n)]


def _reset_field(obj: TaskDistribution, name: str) -> TaskDistribution:
    """``obj`` with field ``name`` (dotted) set to the default distribution's value."""
    default = _get_field(TaskDistribution(), name)
    if "." in name:
        outer, inner = name.split(".")
        return replace(obj, **{outer: replace(getattr(obj, outer), **{inner: default})})
    return replace(obj, **{name: default})
