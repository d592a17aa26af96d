"""Desired load paths and their image in joint space (docs/model.md s. 4 and 7).

A Cartesian path gives the load's desired position, velocity and acceleration
at an array of times.  :class:`JointReference` maps it through the paper's
constrained inverse kinematics with exact first and second derivatives
(:meth:`cpmmc_gym.CPMMCModel.joint_trajectory`): no finite differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from .errors import WorkspaceError

__all__ = ["CartesianPath", "HelixPath", "WaypointPath", "FunctionPath", "JointReference"]


@runtime_checkable
class CartesianPath(Protocol):
    """Anything with ``position``, ``velocity`` and ``acceleration`` of times ``t`` (K,) -> (K, 3)."""

    def position(self, t: np.ndarray) -> np.ndarray: ...

    def velocity(self, t: np.ndarray) -> np.ndarray: ...

    def acceleration(self, t: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class HelixPath:
    """The paper's desired load path (eq. 97, fractions restored).

    X = r sin(w t) + c_x,  Y = r cos(w t) + c_y,  Z = v_z t + z_0

    Defaults: r = 1 m, w = pi/2 rad/s (one revolution in 4 s),
    c = (10, 5/sin(pi/3)) m (the cranes' centroid for D = 20 m),
    v_z = 2 m/s, z_0 = 5 m.
    """

    radius: float = 1.0
    angular_rate: float = math.pi / 2
    centre_x: float = 10.0
    centre_y: float = 5.0 / math.sin(math.pi / 3)
    start_height: float = 5.0
    climb_rate: float = 2.0

    def position(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        w = self.angular_rate
        return np.stack(
            [
                self.radius * np.sin(w * t) + self.centre_x,
                self.radius * np.cos(w * t) + self.centre_y,
                self.climb_rate * t + self.start_height,
            ],
            axis=-1,
        )

    def velocity(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        w = self.angular_rate
        return np.stack(
            [self.radius * w * np.cos(w * t), -self.radius * w * np.sin(w * t), np.full_like(t, self.climb_rate)],
            axis=-1,
        )

    def acceleration(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        w = self.angular_rate
        return np.stack(
            [-self.radius * w * w * np.sin(w * t), -self.radius * w * w * np.cos(w * t), np.zeros_like(t)],
            axis=-1,
        )


class WaypointPath:
    """A user path through waypoints: a C2 cubic spline (scipy), derivatives exact.

    Parameters
    ----------
    times : (K,) increasing array [s]
    points : (K, 3) load positions [m]
    bc_type : scipy ``CubicSpline`` boundary condition; default ``"clamped"``
        (the load starts and ends at rest).
    """

    def __init__(self, times, points, bc_type="clamped"):
        from scipy.interpolate import CubicSpline

        times = np.asarray(times, dtype=float)
        points = np.asarray(points, dtype=float)
        if times.ndim != 1 or times.size < 2 or not np.all(np.diff(times) > 0):
            raise ValueError("times must be a strictly increasing 1-D array of at least 2 instants [s]")
        if points.shape != (times.size, 3) or not np.isfinite(points).all():
            raise ValueError(f"points must be finite with shape ({times.size}, 3), got {points.shape}")
        self._spline = CubicSpline(times, points, bc_type=bc_type)
        self.times = times

    def position(self, t):
        return self._spline(np.asarray(t, dtype=float))

    def velocity(self, t):
        return self._spline(np.asarray(t, dtype=float), 1)

    def acceleration(self, t):
        return self._spline(np.asarray(t, dtype=float), 2)


class FunctionPath:
    """A path from three user callables ``f(t: (K,)) -> (K, 3)`` (position, velocity, acceleration)."""

    def __init__(self, position: Callable, velocity: Callable, acceleration: Callable):
        self.position = position
        self.velocity = velocity
        self.acceleration = acceleration


@dataclass(frozen=True)
class JointReference:
    """A desired trajectory on a time grid, Cartesian and joint space.

    Attributes
    ----------
    t : (K,) times [s]
    P, P_dot, P_ddot : (K, 3) desired load position, velocity, acceleration
    q, q_dot, q_ddot : (K, dof) desired joints q_d(t) = IK(P_d(t)) and exact derivatives
    """

    t: np.ndarray
    P: np.ndarray
    P_dot: np.ndarray
    P_ddot: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_ddot: np.ndarray

    @classmethod
    def from_path(cls, model, path: CartesianPath, times) -> "JointReference":
        """Sample ``path`` at ``times`` and map it through the model's inverse kinematics.

        Raises
        ------
        WorkspaceError
            Naming the first time at which the path leaves the workspace.
        ValueError
            If the path returns arrays of the wrong shape or non-finite values.
        """
        if not isinstance(path, CartesianPath):
            raise ValueError("path must have position(t), velocity(t) and acceleration(t) methods")
        t = np.asarray(times, dtype=float)
        P = np.asarray(path.position(t), dtype=float)
        Pd = np.asarray(path.velocity(t), dtype=float)
        Pdd = np.asarray(path.acceleration(t), dtype=float)
        for name, a in (("position", P), ("velocity", Pd), ("acceleration", Pdd)):
            if a.shape != (t.size, 3):
                raise ValueError(f"path.{name}(t) must return an array of shape ({t.size}, 3), got {a.shape}")
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                k, c = (int(i) for i in bad[0])
                raise ValueError(
                    f"path.{name}(t) must return finite values: got {a[k, c]} at t = {t[k]:.6g} s "
                    f"(time index {k}, coordinate {'XYZ'[c]}), {len(np.unique(bad[:, 0]))} non-finite time(s) in all"
                )
        try:
            q, qd, qdd = model.joint_trajectory(P, Pd, Pdd)
        except WorkspaceError as exc:
            k = exc.index if exc.index is not None else 0
            raise WorkspaceError(
                f"reference path leaves the workspace at t = {t[k]:.3f} s, P = {np.round(P[k], 3).tolist()}: {exc}",
                exc.status,
                k,
            ) from None
        for a in (t, P, Pd, Pdd, q, qd, qdd):
            a.setflags(write=False)
        return cls(t, P, Pd, Pdd, q, qd, qdd)
