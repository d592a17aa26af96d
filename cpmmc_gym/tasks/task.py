"""One task of the benchmark: path, duration, payload, disturbance, noise and model error (docs/model.md s. 12.2).

A :class:`Task` is a frozen, JSON-serialisable description. It builds what an
env needs (the path, the nominal and the true :class:`~cpmmc_gym.CPMMCParams`,
the disturbance) but runs nothing itself. Bounds of every field are physical
limits of validity (:data:`PHYSICAL_BOUNDS`), wider than the ranges the
default :class:`~cpmmc_gym.tasks.TaskDistribution` samples.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from ..disturbances import PaperDisturbance, SmoothNoise
from ..params import CPMMCParams
from ._checks import check_integer, check_number
from .paths import HelixParameters, LiftParameters, PathParameters, WaypointParameters, path_parameters_from_dict

__all__ = ["PHYSICAL_BOUNDS", "DisturbanceSpec", "ModelError", "Task"]

#: (low, high, unit) of every bounded scalar field of :class:`DisturbanceSpec`,
#: :class:`ModelError` and :class:`Task`; values outside are rejected. Limits
#: of validity, not sampling ranges (see s. 12.2 for the reasons).
PHYSICAL_BOUNDS: dict[str, tuple[float, float, str]] = {
    "duration": (0.01, 600.0, "s"),
    "payload_mass": (100.0, 20000.0, "kg"),
    "observation_noise_std": (0.0, 0.1, "(observation units)"),
    "amplitude_scale": (0.0, 100.0, ""),
    "frequency_scale": (0.01, 10.0, ""),
    "phase": (0.0, 2.0 * math.pi, "rad"),
    "noise_std_slewing": (0.0, 1e5, "N m"),
    "noise_std_cable": (0.0, 1e5, "N"),
    "payload_mass_ratio": (0.25, 4.0, ""),
    "boom_mass_ratio": (0.25, 4.0, ""),
    "turret_inertia_ratio": (0.25, 4.0, ""),
    "slewing_coulomb_friction": (0.0, 2e4, "N m"),
    "slewing_viscous_friction": (0.0, 1e5, "N m s/rad"),
    "winch_coulomb_friction": (0.0, 2e4, "N"),
    "winch_viscous_friction": (0.0, 1e5, "N s/m"),
    "slewing_lag": (0.0, 1.0, "s"),
    "winch_lag": (0.0, 1.0, "s"),
    "cylinder_lag": (0.0, 1.0, "s"),
    "rope_stiffness": (1e5, 1e10, "N"),
}


def _check_field(owner: str, name: str, value) -> float:
    lo, hi, unit = PHYSICAL_BOUNDS[name]
    return check_number(owner, name, value, lo, hi, unit, low_open=(name in ("duration", "frequency_scale")))


def _check_fields(obj, names) -> None:
    for name in names:
        object.__setattr__(obj, name, _check_field(type(obj).__name__, name, getattr(obj, name)))


@dataclass(frozen=True)
class DisturbanceSpec:
    """The disturbance of a task: eq. 98 scaled and shifted, plus seeded non-repetitive noise.

    Parameters
    ----------
    amplitude_scale : float
        ``a``, multiplies both amplitudes of eq. 98 (200 N m, 100 N); 0 removes it.
    frequency_scale : float
        ``f``, multiplies both frequencies of eq. 98 (5 and 20 rad/s), > 0.
    phase : float
        ``phi`` [rad] in [0, 2 pi], added to both sines.
    noise_std_slewing, noise_std_cable : float
        Standard deviations of :class:`cpmmc_gym.disturbances.SmoothNoise`
        on the slewing joints [N m] and on the winches and cylinders [N].
    noise_seed : int
        Seed of the noise; trial ``j`` of the task draws its noise from
        ``np.random.default_rng([noise_seed, j])``, so the noise differs
        between trials (it is non-repetitive) yet every trial is reproducible.
    """

    amplitude_scale: float = 1.0
    frequency_scale: float = 1.0
    phase: float = 0.0
    noise_std_slewing: float = 0.0
    noise_std_cable: float = 0.0
    noise_seed: int = 0

    def __post_init__(self) -> None:
        _check_fields(self, ("amplitude_scale", "frequency_scale", "phase", "noise_std_slewing", "noise_std_cable"))
        object.__setattr__(self, "noise_seed", check_integer("DisturbanceSpec", "noise_seed", self.noise_seed,
                                                             0, 2**63 - 1))

    @property
    def has_noise(self) -> bool:
        """Whether any noise std is positive."""
        return self.noise_std_slewing > 0 or self.noise_std_cable > 0

    def repetitive(self, dof: int) -> PaperDisturbance:
        """The repetitive part, the same in every trial: eq. 98 scaled and shifted, ``t (K,) -> (K, dof)``."""
        a = self.amplitude_scale
        return PaperDisturbance(dof=dof, slewing_amplitude=200.0 * a, cable_amplitude=100.0 * a,
                                frequency_scale=self.frequency_scale, phase=self.phase)

    def noise_std(self, dof: int) -> np.ndarray:
        """Per-joint noise std, shape (dof,) [N m, N]: the env's ``disturbance_noise_std``."""
        return np.array([self.noise_std_slewing] * 3 + [self.noise_std_cable] * (dof - 3))

    def noise(self, dof: int, duration: float, trial: int = 0) -> SmoothNoise:
        """The seeded noise of trial ``trial`` (0, 1, ...) of the task: a callable ``t -> (K, dof)``."""
        check_integer("DisturbanceSpec.noise", "trial", trial, 0, 2**31 - 1)
        rng = np.random.default_rng([self.noise_seed, trial])
        return SmoothNoise(self.noise_std(dof), dof, duration, rng)


@dataclass(frozen=True)
class ModelError:
    """How the true plant differs from the nominal model the controllers get (s. 12.2).

    Ratios are true / nominal. The first three change fields of
    :class:`~cpmmc_gym.CPMMCParams` (:meth:`apply`); friction and lag are the
    envs' :class:`~cpmmc_gym.actuators.ActuatorDynamics` (docs/model.md s. 13);
    ``rope_stiffness`` needs an env with ``cable="elastic"`` (s. 10).

    Parameters
    ----------
    payload_mass_ratio : float
        True payload mass over the nominal one.
    boom_mass_ratio : float
        True boom mass over the nominal one. The boom is a uniform rod
        (``Jbar = m_L L^2/3``, eq. 49), so this is also the ratio of its
        inertias, and its weight scales with it (it works on the cylinders
        of the 9-input model only).
    turret_inertia_ratio : float
        True ``J_r`` over the nominal one.
    slewing_coulomb_friction : float
        Coulomb friction torque of each slewing bearing [N m], opposing the slewing rate.
    slewing_viscous_friction : float
        Viscous friction of each slewing bearing [N m s/rad].
    winch_coulomb_friction : float
        Coulomb friction force of each winch, at the cable [N].
    winch_viscous_friction : float
        Viscous friction of each winch, at the cable [N s/m].
    slewing_lag, winch_lag, cylinder_lag : float
        Time constants [s] of first-order lags between commanded and applied
        force, ``T dtau/dt = tau_cmd - tau``, per actuator kind; 0 = no lag.
    rope_stiffness : float or None
        Axial rigidity ``EA`` [N] of the ropes of the elastic plant (s. 10);
        None: rigid cables (the plant of s. 5).
    """

    payload_mass_ratio: float = 1.0
    boom_mass_ratio: float = 1.0
    turret_inertia_ratio: float = 1.0
    slewing_coulomb_friction: float = 0.0
    slewing_viscous_friction: float = 0.0
    winch_coulomb_friction: float = 0.0
    winch_viscous_friction: float = 0.0
    slewing_lag: float = 0.0
    winch_lag: float = 0.0
    cylinder_lag: float = 0.0
    rope_stiffness: float | None = None

    def __post_init__(self) -> None:
        _check_fields(self, [f.name for f in fields(self) if f.name != "rope_stiffness"])
        if self.rope_stiffness is not None:
            _check_fields(self, ("rope_stiffness",))

    @property
    def is_exact(self) -> bool:
        """Whether the true plant is the nominal model (no error of any kind)."""
        return self == ModelError()

    @property
    def has_unmodelled_effects(self) -> bool:
        """Whether friction, actuator lag or elastic ropes are present (which :meth:`apply` cannot express)."""
        d = ModelError()
        return any(getattr(self, n) != getattr(d, n) for n in (
            "slewing_coulomb_friction", "slewing_viscous_friction", "winch_coulomb_friction",
            "winch_viscous_friction", "slewing_lag", "winch_lag", "cylinder_lag", "rope_stiffness"))

    def apply(self, nominal: CPMMCParams) -> CPMMCParams:
        """The true plant's :class:`~cpmmc_gym.CPMMCParams`: ``nominal`` with the three ratios applied."""
        if not isinstance(nominal, CPMMCParams):
            raise ValueError(f"nominal must be a CPMMCParams, got {type(nominal).__name__}")
        return nominal.replace(
            payload_mass=nominal.payload_mass * self.payload_mass_ratio,
            boom_mass=nominal.boom_mass * self.boom_mass_ratio,
            turret_inertia=nominal.turret_inertia * self.turret_inertia_ratio,
        )


_PATH_TYPES = (HelixParameters, LiftParameters, WaypointParameters)


@dataclass(frozen=True)
class Task:
    """A trial to be tracked: a path, its duration, a payload, a disturbance, noise and model error.

    Parameters
    ----------
    path : HelixParameters, LiftParameters or WaypointParameters
        The desired load path (``path.build()`` gives the CartesianPath).
    duration : float
        Trial length T [s]; the env's control step must divide it.
    payload_mass : float
        The **nominal** payload mass [kg], the one controllers are told; the
        plant's is ``payload_mass * model_error.payload_mass_ratio``.
    disturbance : DisturbanceSpec
        Repetitive eq.-98-type disturbance plus seeded noise.
    observation_noise_std : float
        Std of the seeded Gaussian noise on every observation entry (the env's
        ``observation_noise_std``), in the entry's own unit (rad, m, m/s...).
    model_error : ModelError
        The true plant relative to the nominal model.
    """

    path: PathParameters = field(default_factory=HelixParameters)
    duration: float = 4.0
    payload_mass: float = 3000.0
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    observation_noise_std: float = 0.0
    model_error: ModelError = field(default_factory=ModelError)

    def __post_init__(self) -> None:
        if not isinstance(self.path, _PATH_TYPES):
            raise ValueError(f"Task.path must be one of {[c.__name__ for c in _PATH_TYPES]}, "
                             f"got {type(self.path).__name__}")
        if not isinstance(self.disturbance, DisturbanceSpec):
            raise ValueError(f"Task.disturbance must be a DisturbanceSpec, got {type(self.disturbance).__name__}")
        if not isinstance(self.model_error, ModelError):
            raise ValueError(f"Task.model_error must be a ModelError, got {type(self.model_error).__name__}")
        _check_fields(self, ("duration", "payload_mass", "observation_noise_std"))
        if isinstance(self.path, LiftParameters) and self.path.move_end > self.duration:
            raise ValueError(f"Task.duration ({self.duration} s) must be >= the lift's move_end "
                             f"({self.path.move_end} s)")
        if isinstance(self.path, WaypointParameters) and self.path.times[-1] < self.duration:
            raise ValueError(f"Task.duration ({self.duration} s) must be <= the last waypoint's time "
                             f"({self.path.times[-1]} s): the spline is not defined beyond it")

    # ------------------------------------------------------------------ what an env needs
    def build_path(self):
        """The desired load path, a :class:`~cpmmc_gym.trajectory.CartesianPath`."""
        return self.path.build()

    def nominal_params(self, base: CPMMCParams | None = None) -> CPMMCParams:
        """The nominal model's parameters: ``base`` (default Table 1) with this task's payload mass."""
        base = CPMMCParams() if base is None else base
        if not isinstance(base, CPMMCParams):
            raise ValueError(f"base must be a CPMMCParams, got {type(base).__name__}")
        return base.replace(payload_mass=self.payload_mass)

    def true_params(self, base: CPMMCParams | None = None) -> CPMMCParams:
        """The true plant's parameters: :meth:`nominal_params` with :attr:`model_error` applied."""
        return self.model_error.apply(self.nominal_params(base))

    def n_steps(self, dt: float = 0.01) -> int:
        """Control steps of a trial with step ``dt`` [s] (ValueError if ``dt`` does not divide the duration)."""
        check_number("Task.n_steps", "dt", dt, 0.0, 1.0, "s", low_open=True)
        n = int(round(self.duration / dt))
        if n < 1 or abs(n * dt - self.duration) > 1e-9 * self.duration:
            raise ValueError(f"Task.duration ({self.duration} s) must be a whole multiple of dt ({dt} s)")
        return n

    def times(self, dt: float = 0.01) -> np.ndarray:
        """The control grid t_k = k dt, k = 0..K [s]."""
        return np.arange(self.n_steps(dt) + 1) * dt

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict; :meth:`from_dict` inverts it exactly."""
        return {
            "path": self.path.to_dict(),
            "duration": self.duration,
            "payload_mass": self.payload_mass,
            "disturbance": asdict(self.disturbance),
            "observation_noise_std": self.observation_noise_std,
            "model_error": asdict(self.model_error),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Task":
        """The task of a :meth:`to_dict` dict (ValueError naming a missing or unknown key)."""
        if not isinstance(data, dict):
            raise ValueError(f"a task must be a dict, got {type(data).__name__}")
        keys = {f.name for f in fields(cls)}
        unknown = set(data) - keys
        if unknown:
            raise ValueError(f"unknown task keys {sorted(unknown)}; a task has the keys {sorted(keys)}")
        values = dict(data)
        if "path" in values:
            values["path"] = path_parameters_from_dict(values["path"])
        for name, kind in (("disturbance", DisturbanceSpec), ("model_error", ModelError)):
            if name in values:
                sub = values[name]
                allowed = {f.name for f in fields(kind)}
                if not isinstance(sub, dict) or set(sub) - allowed:
                    raise ValueError(f"task {name!r} must be a dict with keys among {sorted(allowed)}, got {sub!r}")
                values[name] = kind(**sub)
        return cls(**values)
