"""Parameterised families of desired load paths that fit the CPMMC workspace (docs/model.md s. 12.1).

Three kinds of path parameters, each a frozen dataclass with ``build()`` to a
:class:`cpmmc_gym.trajectory.CartesianPath` and a JSON form:

* :class:`HelixParameters`: the paper's helix (eq. 97) with any radius,
  angular rate and sense, climb rate (negative: descending), centre and start
  height; builds a :class:`cpmmc_gym.trajectory.HelixPath`;
* :class:`LiftParameters`: a point-to-point lift through waypoints (two: a
  straight line; more: a spline), moved with a minimum-jerk time law between
  two instants and at rest (hovering) before and after; builds a
  :class:`LiftPath`;
* :class:`WaypointParameters`: times and points of a user's path file;
  builds a :class:`cpmmc_gym.trajectory.WaypointPath`.

Two families sample them, :class:`HelixFamily` and :class:`LiftFamily`; each
is a frozen dataclass of parameter ranges with ``sample(rng, duration)``.
:func:`load_path_file` reads a JSON or YAML file of waypoints.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, ClassVar, Union

import numpy as np

from ..errors import WorkspaceError
from ..params import CPMMCParams
from ..trajectory import HelixPath, WaypointPath
from ._checks import check_integer, check_number, check_probability, check_range, check_weights, choice, uniform

__all__ = [
    "WORKSPACE_HEIGHT_BAND",
    "WORKSPACE_RADIUS",
    "HelixParameters",
    "LiftParameters",
    "WaypointParameters",
    "PathParameters",
    "LiftPath",
    "HelixFamily",
    "LiftFamily",
    "path_parameters_from_dict",
    "workspace_violation",
    "load_waypoints",
    "load_path_file",
]

#: Heights [m] between which every sampled path stays (s. 12.1): 2 m above the
#: ground (rigging and hook block below the load point), 15 m at the top
#: (4.3 m below the 19.3 m boom tips; higher up the cables flatten and the
#: static tensions rise from 1.8x their share at 15 m to 3x at 17 m).
WORKSPACE_HEIGHT_BAND = (2.0, 15.0)
#: Horizontal radius [m] about the cranes' centroid within which the lift
#: family keeps its waypoints (s. 12.1): at rest the cables stay taut with at
#: least 45 % of their share up to 3 m from the centroid at every height of the
#: band, which leaves room for the accelerations of a lateral move.
WORKSPACE_RADIUS = 3.0

_LENGTH_DECIMALS = 3  # sampled lengths on a 1 mm grid
_RATE_DECIMALS = 4  # angular and climb rates on a 1e-4 grid
_TIME_DECIMALS = 2  # instants on the 10 ms control grid


def _centroid(params: CPMMCParams | None = None) -> np.ndarray:
    return (params or CPMMCParams()).centroid


# =========================================================================== parameters
@dataclass(frozen=True)
class HelixParameters:
    """A helix about a vertical axis (eq. 97 generalised), as :class:`~cpmmc_gym.trajectory.HelixPath`.

    ``X = r sin(w t) + c_x``, ``Y = r cos(w t) + c_y``, ``Z = v_z t + z_0``:
    the load starts at ``(c_x, c_y + r, z_0)`` and turns clockwise seen from
    above for ``w > 0`` (the paper's sense), counter-clockwise for ``w < 0``.

    Parameters
    ----------
    radius : float
        ``r`` [m], > 0.
    angular_rate : float
        ``w`` [rad/s], non-zero; its sign is the sense of rotation.
    centre_x, centre_y : float
        Axis of the helix [m].
    start_height : float
        ``z_0`` [m], > 0.
    climb_rate : float
        ``v_z`` [m/s]; 0 holds the height, negative descends.
    """

    family: ClassVar[str] = "helix"
    # defaults: the paper's helix (eq. 97), as trajectory.HelixPath defines it
    radius: float = HelixPath.radius
    angular_rate: float = HelixPath.angular_rate
    centre_x: float = HelixPath.centre_x
    centre_y: float = HelixPath.centre_y
    start_height: float = HelixPath.start_height
    climb_rate: float = HelixPath.climb_rate

    def __post_init__(self) -> None:
        o = "HelixParameters"
        check_number(o, "radius", self.radius, 0.0, 100.0, "m", low_open=True)
        check_number(o, "angular_rate", self.angular_rate, -100.0, 100.0, "rad/s")
        if self.angular_rate == 0:
            raise ValueError(f"{o}.angular_rate must be non-zero (its sign is the sense of rotation) [rad/s]")
        check_number(o, "centre_x", self.centre_x, -1e3, 1e3, "m")
        check_number(o, "centre_y", self.centre_y, -1e3, 1e3, "m")
        check_number(o, "start_height", self.start_height, 0.0, 1e3, "m", low_open=True)
        check_number(o, "climb_rate", self.climb_rate, -100.0, 100.0, "m/s")

    @property
    def reversed(self) -> bool:
        """Whether the helix turns against the paper's sense (``angular_rate < 0``)."""
        return self.angular_rate < 0

    def build(self) -> HelixPath:
        """The :class:`~cpmmc_gym.trajectory.HelixPath` of these parameters."""
        return HelixPath(**{f.name: getattr(self, f.name) for f in fields(self)})

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"family": "helix", "parameters": {...}}``."""
        return {"family": self.family, "parameters": asdict(self)}


def _minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] and its first two derivatives."""
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


class LiftPath:
    """A lift through waypoints with a minimum-jerk time law; at rest outside ``[move_start, move_end]``.

    The geometric curve ``C(sigma)``, ``sigma`` in [0, 1], is the natural cubic
    spline through the waypoints at evenly spaced ``sigma`` (two waypoints: the
    straight segment between them). The time law is
    ``sigma = s((t - t_0)/(t_1 - t_0))``, ``s(u) = 10u^3 - 15u^4 + 6u^5``,
    clipped to [0, 1], so ``P(t) = C(sigma(t))`` with exact derivatives
    ``P' = C' sigma'`` and ``P'' = C'' sigma'^2 + C' sigma''``. ``s'`` and
    ``s''`` vanish at both ends, so the load leaves and reaches its rest
    points with zero velocity and acceleration: the path is C2 across the
    hover phases, and the inverse-dynamics feedforward has no jumps.

    Parameters
    ----------
    waypoints : (K, 3) array, K >= 2
        Load positions [m]; the first is the start, the last the end.
    move_start, move_end : float
        The instants [s] at which the move begins and ends, ``move_end > move_start``.
    """

    def __init__(self, waypoints, move_start: float, move_end: float):
        from scipy.interpolate import CubicSpline

        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
            raise ValueError(f"LiftPath.waypoints must be a finite (K, 3) array with K >= 2, got shape {pts.shape}")
        if not (math.isfinite(move_start) and math.isfinite(move_end) and move_end > move_start):
            raise ValueError(f"LiftPath needs finite move_start < move_end [s], got {move_start!r}, {move_end!r}")
        self.waypoints = pts
        self.move_start = float(move_start)
        self.move_end = float(move_end)
        self._curve = CubicSpline(np.linspace(0.0, 1.0, pts.shape[0]), pts, bc_type="natural")

    def _law(self, t):
        t = np.asarray(t, dtype=float)
        T = self.move_end - self.move_start
        tau = np.clip((t - self.move_start) / T, 0.0, 1.0)
        s, ds, dds = _minimum_jerk(tau)
        return s, ds / T, dds / (T * T)

    def position(self, t) -> np.ndarray:
        s, _, _ = self._law(t)
        return self._curve(s)

    def velocity(self, t) -> np.ndarray:
        s, sd, _ = self._law(t)
        return self._curve(s, 1) * sd[..., None]

    def acceleration(self, t) -> np.ndarray:
        s, sd, sdd = self._law(t)
        return self._curve(s, 2) * (sd * sd)[..., None] + self._curve(s, 1) * sdd[..., None]


def _point_tuple(owner: str, name: str, points) -> tuple[tuple[float, float, float], ...]:
    try:
        a = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a (K, 3) array of finite numbers [m], got {points!r}") from None
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 2 or not np.isfinite(a).all():
        raise ValueError(f"{owner}.{name} must be a finite (K, 3) array with K >= 2 [m], got shape {a.shape}")
    return tuple(tuple(float(x) for x in row) for row in a)


@dataclass(frozen=True)
class LiftParameters:
    """A straight (two waypoints) or spline (more) lift, at rest outside ``[move_start, move_end]``.

    Parameters
    ----------
    waypoints : tuple of (x, y, z)
        At least two load positions [m]: start, optional via points, end.
    move_start, move_end : float
        The move's first and last instants [s], ``0 <= move_start < move_end``;
        before and after, the load hovers at the first and the last waypoint.
    """

    family: ClassVar[str] = "lift"
    waypoints: tuple[tuple[float, float, float], ...]
    move_start: float
    move_end: float

    def __post_init__(self) -> None:
        o = "LiftParameters"
        object.__setattr__(self, "waypoints", _point_tuple(o, "waypoints", self.waypoints))
        check_number(o, "move_start", self.move_start, 0.0, 3600.0, "s")
        check_number(o, "move_end", self.move_end, 0.0, 3600.0, "s")
        if not self.move_end > self.move_start:
            raise ValueError(f"{o}.move_end ({self.move_end}) must be > move_start ({self.move_start}) [s]")

    @property
    def shape(self) -> str:
        """``"straight"`` (two waypoints) or ``"spline"`` (via points)."""
        return "straight" if len(self.waypoints) == 2 else "spline"

    @property
    def height_change(self) -> float:
        """End height minus start height [m]."""
        return self.waypoints[-1][2] - self.waypoints[0][2]

    @property
    def vertical_mode(self) -> str:
        """``"lift"`` (ends higher), ``"hold"`` (same height) or ``"descend"`` (ends lower)."""
        dz = self.height_change
        return "lift" if dz > 0 else ("descend" if dz < 0 else "hold")

    def build(self) -> LiftPath:
        """The :class:`LiftPath` of these parameters."""
        return LiftPath(self.waypoints, self.move_start, self.move_end)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"family": "lift", "parameters": {...}}``."""
        return {"family": self.family, "parameters": {"waypoints": [list(p) for p in self.waypoints],
                                                      "move_start": self.move_start, "move_end": self.move_end}}


@dataclass(frozen=True)
class WaypointParameters:
    """A user's path: points at increasing times, joined by a clamped C2 spline (:class:`~cpmmc_gym.trajectory.WaypointPath`).

    Parameters
    ----------
    times : tuple of float
        Strictly increasing instants [s]; the first must be 0 (the trial's start).
    points : tuple of (x, y, z)
        One load position [m] per instant.
    """

    family: ClassVar[str] = "waypoints"
    times: tuple[float, ...]
    points: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        times, points = _validated_waypoints(self.times, self.points, "WaypointParameters")
        object.__setattr__(self, "times", tuple(float(t) for t in times))
        object.__setattr__(self, "points", tuple(tuple(float(x) for x in p) for p in points))

    def build(self) -> WaypointPath:
        """The :class:`~cpmmc_gym.trajectory.WaypointPath` through these points (at rest at both ends)."""
        return WaypointPath(self.times, self.points)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"family": "waypoints", "parameters": {...}}``."""
        return {"family": self.family, "parameters": {"times": list(self.times),
                                                      "points": [list(p) for p in self.points]}}


PathParameters = Union[HelixParameters, LiftParameters, WaypointParameters]
_PATH_TYPES = {cls.family: cls for cls in (HelixParameters, LiftParameters, WaypointParameters)}


def path_parameters_from_dict(data: dict) -> PathParameters:
    """Inverse of ``to_dict`` of the three path-parameter classes.

    Raises
    ------
    ValueError
        An unknown family (the message lists the known ones) or bad parameters.
    """
    if not isinstance(data, dict) or set(data) != {"family", "parameters"}:
        raise ValueError(f"a path must be a dict with keys 'family' and 'parameters', got {data!r}")
    cls = _PATH_TYPES.get(data["family"])
    if cls is None:
        raise ValueError(f"path family must be one of {sorted(_PATH_TYPES)}, got {data['family']!r}")
    params = data["parameters"]
    if not isinstance(params, dict):
        raise ValueError(f"path parameters must be a dict, got {params!r}")
    try:
        return cls(**params)
    except TypeError as exc:
        names = [f.name for f in fields(cls)]
        raise ValueError(f"{cls.__name__} takes the parameters {names}, got {sorted(params)}") from exc


# =========================================================================== families
def _check_band(owner: str, band) -> tuple[float, float]:
    lo, hi = check_range(owner, "height_band", band, 0.0, 100.0, "m", low_open=True)
    if hi <= lo:
        raise ValueError(f"{owner}.height_band must have low < high [m], got {band!r}")
    return lo, hi


def _disc_point(rng: np.random.Generator, r_min: float, r_max: float) -> tuple[float, float]:
    """A point uniform over the annulus r_min <= r <= r_max (two draws): (radius, angle)."""
    r = math.sqrt(r_min**2 + (r_max**2 - r_min**2) * float(rng.random()))
    return r, 2.0 * math.pi * float(rng.random())


@dataclass(frozen=True)
class HelixFamily:
    """Ranges of helices (:class:`HelixParameters`); the defaults fit the default CPMMC (s. 12.1).

    Every range is ``(low, high)``, sampled uniformly.

    Parameters
    ----------
    radius : (float, float)
        Helix radius [m]. Default (0.25, 1.5): the paper's 1 m in the middle.
    angular_rate : (float, float)
        Magnitude of the angular rate [rad/s], > 0. Default (0.3, 1.8): the
        paper's pi/2 near the top. The centripetal acceleration ``r w^2``
        is what tilts the cable forces; the paper's helix (2.5 m/s^2) keeps
        only 14 % of a cable's static share, so larger products are mostly
        rejected by the feasibility check.
    reverse_probability : float
        Probability of turning against the paper's sense (``w < 0``). Default 0.5.
    climb_rate : (float, float)
        [m/s]; negative values descend. Default (-2.0, 2.5): the paper's
        +2 m/s inside. For a trial of duration T the range is intersected
        with ``+-(z_hi - z_lo)/T`` so that the helix fits the height band.
    centre_offset : (float, float)
        Distance of the helix axis from the cranes' centroid [m], uniform over
        the annulus. Default (0, 1.0).
    height_band : (float, float)
        ``(z_lo, z_hi)`` [m]; the start height is uniform over the heights that
        keep the whole helix inside. Default :data:`WORKSPACE_HEIGHT_BAND`.
    """

    radius: tuple[float, float] = (0.25, 1.5)
    angular_rate: tuple[float, float] = (0.3, 1.8)
    reverse_probability: float = 0.5
    climb_rate: tuple[float, float] = (-2.0, 2.5)
    centre_offset: tuple[float, float] = (0.0, 1.0)
    height_band: tuple[float, float] = WORKSPACE_HEIGHT_BAND

    def __post_init__(self) -> None:
        o = "HelixFamily"
        object.__setattr__(self, "radius", check_range(o, "radius", self.radius, 0.0, 100.0, "m", low_open=True))
        object.__setattr__(self, "angular_rate",
                           check_range(o, "angular_rate", self.angular_rate, 0.0, 100.0, "rad/s", low_open=True))
        object.__setattr__(self, "reverse_probability", check_probability(o, "reverse_probability",
                                                                          self.reverse_probability))
        object.__setattr__(self, "climb_rate", check_range(o, "climb_rate", self.climb_rate, -100.0, 100.0, "m/s"))
        object.__setattr__(self, "centre_offset",
                           check_range(o, "centre_offset", self.centre_offset, 0.0, 100.0, "m"))
        object.__setattr__(self, "height_band", _check_band(o, self.height_band))

    def climb_range(self, duration: float) -> tuple[float, float]:
        """The climb rates [m/s] whose helix of ``duration`` fits the height band (may raise)."""
        lo, hi = self.height_band
        limit = (hi - lo) / duration
        c_lo, c_hi = max(self.climb_rate[0], -limit), min(self.climb_rate[1], limit)
        if c_lo > c_hi:
            raise ValueError(
                f"HelixFamily.climb_rate {self.climb_rate} m/s: no climb rate in it keeps a {duration:g} s helix "
                f"inside the height band {self.height_band} m (|climb rate| <= {limit:.4g} m/s)"
            )
        return c_lo, c_hi

    def sample(self, rng: np.random.Generator, duration: float,
               params: CPMMCParams | None = None) -> HelixParameters:
        """One helix of a trial of ``duration`` [s] (seven draws from ``rng``).

        ``params`` gives the cranes' centroid (default geometry if None).
        """
        c = _centroid(params)
        radius = uniform(rng, self.radius, _LENGTH_DECIMALS)
        rate = uniform(rng, self.angular_rate, _RATE_DECIMALS)
        if float(rng.random()) < self.reverse_probability:
            rate = -rate
        climb = uniform(rng, self.climb_range(duration), _RATE_DECIMALS)
        offset, angle = _disc_point(rng, *self.centre_offset)
        lo, hi = self.height_band
        rise = climb * duration
        z0 = uniform(rng, (lo + max(0.0, -rise), hi - max(0.0, rise)), _LENGTH_DECIMALS)
        return HelixParameters(
            radius=radius,
            angular_rate=rate,
            centre_x=round(float(c[0] + offset * math.cos(angle)), _LENGTH_DECIMALS),
            centre_y=round(float(c[1] + offset * math.sin(angle)), _LENGTH_DECIMALS),
            start_height=z0,
            climb_rate=climb,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the ranges (tuples as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


#: order of :attr:`LiftFamily.vertical_mode_weights`
VERTICAL_MODES = ("lift", "hold", "descend")


@dataclass(frozen=True)
class LiftFamily:
    """Ranges of straight and spline lifts with lateral moves, which rise, hold their height or descend.

    A lift starts at rest, moves from its start point to its end point with a
    minimum-jerk time law, and hovers at rest before and after
    (:class:`LiftParameters`). Every waypoint lies inside the disc of radius
    ``workspace_radius`` about the cranes' centroid and inside the height band.

    Parameters
    ----------
    lateral_move : (float, float)
        Horizontal distance start to end [m]. Default (0, 3.0). Must not exceed
        twice ``workspace_radius``.
    height_change : (float, float)
        Magnitude of the vertical move of a rising or descending lift [m], > 0.
        Default (1.0, 6.0).
    vertical_mode_weights : (float, float, float)
        Weights of rising, holding the height and descending, in the order of
        :data:`VERTICAL_MODES`. Default (0.4, 0.2, 0.4).
    spline_probability : float
        Probability of a spline lift (via points) rather than a straight one. Default 0.5.
    via_points : (int, int)
        Number of via points of a spline lift, inclusive range. Default (1, 2).
    spline_deviation : (float, float)
        Horizontal offset of each via point from the straight line [m], all
        on one side (a random one), perpendicular to the move (in a random
        direction if the move is vertical): the lift bows out, it does not
        zigzag. Default (0.2, 0.8).
    hold_fraction : (float, float)
        Fraction of the trial spent hovering at rest, split at random between
        the start and the end. Default (0, 0.4).
    workspace_radius : float
        [m]; default :data:`WORKSPACE_RADIUS`.
    height_band : (float, float)
        [m]; default :data:`WORKSPACE_HEIGHT_BAND`.
    """

    lateral_move: tuple[float, float] = (0.0, 3.0)
    height_change: tuple[float, float] = (1.0, 6.0)
    vertical_mode_weights: tuple[float, float, float] = (0.4, 0.2, 0.4)
    spline_probability: float = 0.5
    via_points: tuple[int, int] = (1, 2)
    spline_deviation: tuple[float, float] = (0.2, 0.8)
    hold_fraction: tuple[float, float] = (0.0, 0.4)
    workspace_radius: float = WORKSPACE_RADIUS
    height_band: tuple[float, float] = WORKSPACE_HEIGHT_BAND

    def __post_init__(self) -> None:
        o = "LiftFamily"
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("workspace_radius", check_number(o, "workspace_radius", self.workspace_radius, 0.0, 100.0, "m",
                                              low_open=True))
        set_("lateral_move", check_range(o, "lateral_move", self.lateral_move, 0.0, 2.0 * self.workspace_radius,
                                         "m (at most twice workspace_radius)"))
        set_("height_change", check_range(o, "height_change", self.height_change, 0.0, 100.0, "m", low_open=True))
        set_("vertical_mode_weights", check_weights(o, "vertical_mode_weights", self.vertical_mode_weights,
                                                    VERTICAL_MODES))
        set_("spline_probability", check_probability(o, "spline_probability", self.spline_probability))
        try:
            n_lo, n_hi = self.via_points
        except (TypeError, ValueError):
            raise ValueError(f"{o}.via_points must be a pair (low, high) of integers in [1, 8], "
                             f"got {self.via_points!r}") from None
        n_lo, n_hi = check_integer(o, "via_points", n_lo, 1, 8), check_integer(o, "via_points", n_hi, 1, 8)
        if n_lo > n_hi:
            raise ValueError(f"{o}.via_points must have low <= high, got {self.via_points!r}")
        set_("via_points", (n_lo, n_hi))
        set_("spline_deviation", check_range(o, "spline_deviation", self.spline_deviation, 0.0, 100.0, "m"))
        set_("hold_fraction", check_range(o, "hold_fraction", self.hold_fraction, 0.0, 0.9))
        set_("height_band", _check_band(o, self.height_band))
        lo, hi = self.height_band
        weights = self.vertical_mode_weights
        if (weights[0] > 0 or weights[2] > 0) and self.height_change[0] > hi - lo:
            raise ValueError(f"{o}.height_change {self.height_change} m: no rising or descending lift fits the "
                             f"height band {self.height_band} m (span {hi - lo:g} m)")

    def sample(self, rng: np.random.Generator, duration: float,
               params: CPMMCParams | None = None) -> LiftParameters:
        """One lift of a trial of ``duration`` [s]; ``params`` gives the centroid (default geometry if None)."""
        c = _centroid(params)
        R = self.workspace_radius
        # timing: hover for a fraction of the trial, split between start and end
        hold = uniform(rng, self.hold_fraction, 3) * duration
        before = hold * float(rng.random())
        move_start = round(before, _TIME_DECIMALS)
        move_end = round(duration - (hold - before), _TIME_DECIMALS)
        move_end = min(max(move_end, move_start + 0.01), duration)
        # horizontal: lateral distance d, then a start point from which some heading stays in the disc
        d = uniform(rng, self.lateral_move, _LENGTH_DECIMALS)
        r_s, a_s = _disc_point(rng, max(0.0, d - R), R)
        if d > 0 and r_s > 0:
            k = (R * R - r_s * r_s - d * d) / (2.0 * d * r_s)  # cos of the heading relative to the start's bearing
            half_excluded = math.acos(max(-1.0, min(1.0, k)))  # headings within it of the bearing leave the disc
            heading = a_s + half_excluded + (2.0 * math.pi - 2.0 * half_excluded) * float(rng.random())
        else:
            heading = 2.0 * math.pi * float(rng.random())
        start_xy = np.array([r_s * math.cos(a_s), r_s * math.sin(a_s)])
        move = d * np.array([math.cos(heading), math.sin(heading)])
        end_xy = start_xy + move
        # vertical
        lo, hi = self.height_band
        mode = VERTICAL_MODES[choice(rng, self.vertical_mode_weights)]
        dz_mag = uniform(rng, (self.height_change[0], min(self.height_change[1], hi - lo)), _LENGTH_DECIMALS)
        dz = {"lift": dz_mag, "hold": 0.0, "descend": -dz_mag}[mode]
        z0 = uniform(rng, (lo + max(0.0, -dz), hi - max(0.0, dz)), _LENGTH_DECIMALS)
        start = np.array([start_xy[0], start_xy[1], z0])
        end = np.array([end_xy[0], end_xy[1], z0 + dz])
        points = [start]
        # spline via points: displaced horizontally from the straight line, kept inside the disc
        if float(rng.random()) < self.spline_probability:
            n_via = self.via_points[0] + int(rng.integers(0, self.via_points[1] - self.via_points[0] + 1))
            if d > 0:
                direction = np.array([-move[1], move[0]]) / d
            else:
                angle = 2.0 * math.pi * float(rng.random())
                direction = np.array([math.cos(angle), math.sin(angle)])
            direction *= 1.0 if rng.random() < 0.5 else -1.0  # one side for every via point: a bow, no zigzag
            for j in range(1, n_via + 1):
                base = start + (end - start) * j / (n_via + 1)
                dev = uniform(rng, self.spline_deviation, _LENGTH_DECIMALS)
                xy = base[:2] + dev * direction
                radius = math.hypot(*xy)
                if radius > R:
                    xy *= R / radius
                points.append(np.array([xy[0], xy[1], base[2]]))
        points.append(end)
        waypoints = tuple(
            (round(float(c[0] + p[0]), _LENGTH_DECIMALS), round(float(c[1] + p[1]), _LENGTH_DECIMALS),
             round(float(p[2]), _LENGTH_DECIMALS))
            for p in points
        )
        return LiftParameters(waypoints=waypoints, move_start=move_start, move_end=move_end)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the ranges (tuples as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


# =========================================================================== path files
def _validated_waypoints(times, points, owner: str) -> tuple[np.ndarray, np.ndarray]:
    """Times and points as arrays, or a ValueError naming the point index and its time."""
    try:
        times = [float(t) for t in times]
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: 'times' must be a list of numbers [s], got {times!r}") from None
    try:
        points = list(points)
    except TypeError:
        raise ValueError(f"{owner}: 'points' must be a list of [x, y, z] points [m], got {points!r}") from None
    if len(times) < 2:
        raise ValueError(f"{owner}: a path needs at least 2 points with times, got {len(times)}")
    if len(points) != len(times):
        raise ValueError(f"{owner}: 'points' must have one point per time: {len(times)} times, {len(points)} points")
    for i, t in enumerate(times):
        if not math.isfinite(t):
            raise ValueError(f"{owner}: the time of point {i} is not finite ({t})")
    if times[0] != 0.0:
        raise ValueError(f"{owner}: point 0 is at t = {times[0]:g} s; the first point must be at t = 0 s "
                         "(the trial's start)")
    out = np.empty((len(times), 3))
    for i, (t, p) in enumerate(zip(times, points)):
        try:
            row = np.asarray(p, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{owner}: point {i} (t = {t:g} s) must be [x, y, z] numbers [m], got {p!r}") from None
        if row.shape != (3,):
            raise ValueError(f"{owner}: point {i} (t = {t:g} s) must have 3 coordinates [x, y, z] [m], got {p!r}")
        if not np.isfinite(row).all():
            raise ValueError(f"{owner}: point {i} (t = {t:g} s) is not finite: {row.tolist()}")
        if i > 0 and not t > times[i - 1]:
            raise ValueError(f"{owner}: times must increase strictly: point {i} (t = {t:g} s) is not after "
                             f"point {i - 1} (t = {times[i - 1]:g} s)")
        out[i] = row
    return np.asarray(times), out


def _read_mapping(path: Path) -> dict:
    text = path.read_text()
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise ValueError(f"{path}: reading a YAML path file needs PyYAML (pip install pyyaml); "
                             "a JSON file needs nothing") from None
        data = yaml.safe_load(text)
    elif path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON: {exc}") from None
    else:
        raise ValueError(f"{path}: a path file must end in .json, .yaml or .yml")
    if not isinstance(data, dict) or not {"times", "points"} <= set(data):
        raise ValueError(f"{path}: a path file must hold a mapping with keys 'times' [s] and 'points' [m], "
                         f"e.g. {{\"times\": [0, 2, 4], \"points\": [[10, 5.77, 5], [11, 5.77, 7], [11, 6.5, 9]]}}")
    return data


def workspace_violation(model, P: np.ndarray, tension_margin: float | None = None) -> tuple[int, str] | None:
    """The first load position of ``P`` (N, 3) outside the workspace, with the reason, or None.

    A position is in the workspace (s. 12.1) when it is above the ground, the
    paper's inverse kinematics reaches it, and the three cables can hold the
    load there at rest with every tension at least ``tension_margin`` of a
    cable's static share ``m g / 3`` (default :data:`~cpmmc_gym.tasks.TENSION_MARGIN`).
    ``model`` is a :class:`~cpmmc_gym.CPMMCModel`.
    """
    if tension_margin is None:
        from .feasibility import TENSION_MARGIN as tension_margin
    P = np.asarray(P, dtype=float).reshape(-1, 3)
    first: tuple[int, str] | None = None

    def keep(k: int, reason: str) -> None:
        nonlocal first
        if first is None or k < first[0]:
            first = (k, reason)

    below = np.flatnonzero(~(P[:, 2] > 0))
    if below.size:
        keep(int(below[0]), "it is not above the ground (Z <= 0)")
    try:
        q = model.inverse_kinematics(P)
    except WorkspaceError as exc:
        keep(exc.index if exc.index is not None else 0, str(exc))
        return first
    share = model.payload_mass * model.params.gravity / 3.0
    ratio = model.cable_tensions(model.gravity_vector(q)).reshape(-1, 3).min(axis=1) / share
    low = np.flatnonzero(ratio < tension_margin)
    if low.size:
        k = int(low[0])
        keep(k, f"the cables cannot hold the load there at rest (smallest static tension {ratio[k]:.3f} m g/3, "
                f"below {tension_margin:g})")
    return first


def load_waypoints(path: str | Path, params: CPMMCParams | None = None, dt: float = 0.01) -> WaypointParameters:
    """Read a path file into :class:`WaypointParameters`, checked against the workspace.

    The file is JSON (``.json``) or YAML (``.yaml``, ``.yml``; only if PyYAML is
    importable) with two keys: ``times``, strictly increasing instants [s]
    starting at 0, and ``points``, one ``[x, y, z]`` load position [m] per time.

    Parameters
    ----------
    path : str or Path
        The file.
    params : CPMMCParams, optional
        Crane geometry for the workspace check (default: the paper's, fixed luffing).
    dt : float
        Grid [s] on which the spline between the points is checked as well.

    Raises
    ------
    ValueError
        A bad shape, a non-finite value, non-increasing times, a first time
        other than 0, or a point outside the workspace
        (:func:`workspace_violation`): the message names the point's index and
        its time. A spline that leaves the workspace between two valid points
        names those two points and the time. Whether the *motion* is
        feasible is :func:`cpmmc_gym.tasks.check_feasibility`'s question.
    """
    from ..model import CPMMCModel

    path = Path(path)
    data = _read_mapping(path)
    times, points = _validated_waypoints(data["times"], data["points"], str(path))
    model = CPMMCModel(params)
    for i, (t, p) in enumerate(zip(times, points)):
        bad = workspace_violation(model, p[None, :])
        if bad is not None:
            raise ValueError(f"{path}: point {i} (t = {t:g} s, P = {p.tolist()} m) is outside the workspace: {bad[1]}")
    waypoints = WaypointParameters(times=tuple(times), points=tuple(map(tuple, points)))
    grid = np.arange(int(math.floor(times[-1] / dt + 1e-9)) + 1) * dt
    P = waypoints.build().position(grid)
    bad = workspace_violation(model, P)
    if bad is not None:
        k = bad[0]
        j = min(int(np.searchsorted(times, grid[k], side="right")) - 1, len(times) - 2)
        raise ValueError(f"{path}: the spline between point {j} (t = {times[j]:g} s) and point {j + 1} "
                         f"(t = {times[j + 1]:g} s) leaves the workspace at t = {grid[k]:.2f} s, "
                         f"P = {np.round(P[k], 3).tolist()} m: {bad[1]}")
    return waypoints


def load_path_file(path: str | Path, params: CPMMCParams | None = None, dt: float = 0.01) -> WaypointPath:
    """Read a JSON or YAML file of waypoints and times into a :class:`~cpmmc_gym.trajectory.WaypointPath`.

    See :func:`load_waypoints` for the format and the errors.
    """
    return load_waypoints(path, params, dt).build()
