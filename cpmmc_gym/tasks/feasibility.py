"""Whether a task can be tracked at all by the rigid plant: the check every sampled task passes (s. 12.3).

A task is **feasible** when, on the control grid ``t_k = k dt`` of its trial:

1. the load stays above the ground (``Z > 0``);
2. the paper's inverse kinematics is valid at every ``P_d(t_k)``
   (:meth:`cpmmc_gym.CPMMCModel.joint_trajectory`: the booms reach, the load
   hangs below the tips, FK gives the point back);
3. the inverse dynamics of the **true** plant along ``q_d(t)`` needs every
   cable tension ``T_i = -tau_{l_i}`` to be at least
   ``tension_margin * m_true g / 3``, a fraction of one cable's static share
   of the true load (default :data:`TENSION_MARGIN`).

Condition 3 is what makes a rigid-cable task trackable: the tension along the
reference is fixed by the load's motion alone (s. 9.1), so no controller can
follow a path whose inverse dynamics asks a cable to push. The disturbance
and the unmodelled effects (friction, lag) act on the actuators, not on the
load, and do not change it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ..errors import WorkspaceError
from ..model import CPMMCModel
from ..params import CPMMCParams
from ._checks import check_number
from .task import Task

__all__ = ["CONTROL_DT", "TENSION_MARGIN", "Feasibility", "check_feasibility", "as_nominals"]

#: The control step of the feasibility grid [s], the env's default ``dt``.
CONTROL_DT = 0.01
#: Minimum cable tension along the reference, as a fraction of one cable's
#: static share ``m g / 3`` of the true load (s. 12.3): 10 %, about 1 kN for 3 t.
#: The paper's helix needs 14 % at its lowest, so it passes; the same helix
#: 1.5x faster or with a 1.5 m radius asks a cable to push and fails.
TENSION_MARGIN = 0.10


@dataclass(frozen=True)
class Feasibility:
    """Result of :func:`check_feasibility`.

    Attributes
    ----------
    feasible : bool
    reason : str
        ``"ok"``, ``"below_ground"``, ``"outside_workspace"`` or ``"tension_margin"``.
    time : float or None
        First grid time [s] at which the task fails (None when feasible).
    min_tension_ratio : float
        Smallest ``T_i / (m_true g / 3)`` along the reference (NaN if the IK failed).
    message : str
        A sentence for error messages.
    """

    feasible: bool
    reason: str
    time: float | None
    min_tension_ratio: float
    message: str


def as_nominals(nominal: CPMMCParams | Iterable[CPMMCParams] | None) -> tuple[CPMMCParams, ...]:
    """The nominal parameter sets a task must be feasible for.

    None gives both default variants, ``CPMMCParams()`` (6 inputs) and
    ``CPMMCParams(luffing="actuated")`` (9 inputs), so that a task is usable
    with either plant.
    """
    if nominal is None:
        return (CPMMCParams(), CPMMCParams(luffing="actuated"))
    if isinstance(nominal, CPMMCParams):
        return (nominal,)
    out = tuple(nominal)
    if not out or not all(isinstance(p, CPMMCParams) for p in out):
        raise ValueError("nominal must be a CPMMCParams, a non-empty sequence of them, or None")
    return out


def check_feasibility(task: Task, nominal: CPMMCParams | Iterable[CPMMCParams] | None = None,
                      tension_margin: float = TENSION_MARGIN, dt: float = CONTROL_DT) -> Feasibility:
    """Check one task on its control grid, vectorised over the grid (one batched IK and ID call per plant).

    Parameters
    ----------
    task : Task
    nominal : CPMMCParams or sequence of them, optional
        Nominal parameters (geometry, luffing variant); the payload mass is
        taken from the task and the model error applied to get the true plant.
        Default: both standard variants (:func:`as_nominals`).
    tension_margin : float
        Fraction of ``m_true g / 3`` in [0, 1).
    dt : float
        Grid step [s]; must divide the task's duration.

    Returns
    -------
    Feasibility
        The first failure over the nominal sets in turn, or the smallest tension ratio if all pass.
    """
    if not isinstance(task, Task):
        raise ValueError(f"task must be a Task, got {type(task).__name__}")
    check_number("check_feasibility", "tension_margin", tension_margin, 0.0, 1.0)
    t = task.times(dt)
    path = task.build_path()
    P, Pd, Pdd = path.position(t), path.velocity(t), path.acceleration(t)
    below = np.flatnonzero(~(P[:, 2] > 0))
    if below.size:
        k = int(below[0])
        return Feasibility(False, "below_ground", float(t[k]), float("nan"),
                           f"the load is not above the ground at t = {t[k]:.2f} s (Z = {P[k, 2]:.3f} m)")
    worst = float("inf")
    for base in as_nominals(nominal):
        true = task.true_params(base)
        model = CPMMCModel(true)
        try:
            q, qd, qdd = model.joint_trajectory(P, Pd, Pdd)
        except WorkspaceError as exc:
            k = exc.index if exc.index is not None else 0
            return Feasibility(False, "outside_workspace", float(t[k]), float("nan"),
                               f"the path leaves the workspace of the {true.luffing}-luffing plant at "
                               f"t = {t[k]:.2f} s, P = {np.round(P[k], 3).tolist()} m")
        tension = model.cable_tensions(model.inverse_dynamics(q, qd, qdd))
        share = true.payload_mass * true.gravity / 3.0
        ratio = tension.min(axis=1) / share
        low = np.flatnonzero(ratio < tension_margin)
        if low.size:
            k = int(low[0])
            return Feasibility(False, "tension_margin", float(t[k]), float(ratio.min()),
                               f"the {true.luffing}-luffing plant needs a cable tension of "
                               f"{ratio[k]:.3f} m g/3 at t = {t[k]:.2f} s, below the margin {tension_margin:g} "
                               f"(smallest along the path {ratio.min():.3f})")
        worst = min(worst, float(ratio.min()))
    return Feasibility(True, "ok", None, worst, f"feasible (smallest cable tension {worst:.3f} m g/3)")
