"""Every status code of the package: its value, its message and its termination reason.

The numba kernels return plain integers (module-level integer constants are
compile-time constants for numba); this module is the one table that gives
them a meaning.  Three families:

* **model validity** (1-6), returned by the kinematics, dynamics and
  integrator kernels (``docs/model.md`` s. 4-6): the state has no valid
  hanging-load configuration, or the equations are singular there;
* **invalid input** (negative): returned before anything is changed;
* **task termination** (10 and up), decided by the env's task
  (:mod:`cpmmc_gym.envs.task`): the state is valid, the trial ends anyway.

``0`` (:data:`OK`) means valid and still running.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = [
    "OK",
    "NO_INTERSECTION",
    "COLLINEAR_TIPS",
    "LOAD_IN_TIP_PLANE",
    "NON_FINITE",
    "OUTSIDE_WORKSPACE",
    "SINGULAR_MASS_MATRIX",
    "INVALID_ACTION",
    "CABLE_SLACK",
    "LOAD_ERROR_LIMIT",
    "LOAD_BELOW_GROUND",
    "STATE_OUT_OF_BOUNDS",
    "Status",
    "STATUSES",
    "STATUS_MESSAGES",
    "TERMINATION_REASONS",
    "status_message",
    "termination_reason",
    "is_model_failure",
]

OK = 0
# model validity (kinematics 1-5, dynamics 6)
NO_INTERSECTION = 1
COLLINEAR_TIPS = 2
LOAD_IN_TIP_PLANE = 3
NON_FINITE = 4
OUTSIDE_WORKSPACE = 5
SINGULAR_MASS_MATRIX = 6
# invalid input: nothing was changed
INVALID_ACTION = -1
# task terminations: the state is valid
CABLE_SLACK = 10
LOAD_ERROR_LIMIT = 11
LOAD_BELOW_GROUND = 12
STATE_OUT_OF_BOUNDS = 13

#: first code of the task family; codes in [1, FIRST_TASK_CODE) are model failures
FIRST_TASK_CODE = 10


class Status(NamedTuple):
    """One status code: its value, a message, and the env's ``termination_reason`` (None: not an ending)."""

    code: int
    message: str
    termination_reason: str | None


#: The one table of status codes.
STATUSES = (
    Status(OK, "ok", None),
    Status(
        NO_INTERSECTION,
        "infeasible: the three cable spheres do not intersect, or a cable length is <= 0 "
        "(no real trilateration root)",
        "infeasible_geometry",
    ),
    Status(COLLINEAR_TIPS, "singular: the three boom tips are (nearly) collinear", "singular_geometry"),
    Status(LOAD_IN_TIP_PLANE, "singular: the load is (nearly) in the plane of the boom tips", "singular_geometry"),
    Status(NON_FINITE, "non-finite state", "non_finite_state"),
    Status(OUTSIDE_WORKSPACE, "target outside the workspace", "infeasible_geometry"),
    Status(SINGULAR_MASS_MATRIX, "singular: the mass matrix is not positive definite", "singular_geometry"),
    Status(INVALID_ACTION, "invalid action: not finite", None),
    Status(CABLE_SLACK, "a cable tension fell below min_tension", "cable_slack"),
    Status(LOAD_ERROR_LIMIT, "the load error |P - P_d| exceeded max_load_error", "load_error_limit"),
    Status(LOAD_BELOW_GROUND, "the load went below the ground (Z < 0)", "load_below_ground"),
    Status(STATE_OUT_OF_BOUNDS, "the observation left its bounds", "state_out_of_bounds"),
)

STATUS_MESSAGES: dict[int, str] = {s.code: s.message for s in STATUSES}
TERMINATION_REASONS: dict[int, str] = {s.code: s.termination_reason for s in STATUSES if s.termination_reason}
_REASONS: dict[int, str | None] = {s.code: s.termination_reason for s in STATUSES}


def status_message(status: int) -> str:
    """Human-readable meaning of a kernel status code."""
    return STATUS_MESSAGES.get(int(status), f"unknown status {status}")


def termination_reason(status: int) -> str | None:
    """The env's ``info["termination_reason"]`` of a status code.

    None for a code that ends nothing (:data:`OK`, still running;
    :data:`INVALID_ACTION`, raised as an error); ``"status_<code>"`` for a
    code this table does not know.
    """
    code = int(status)
    return _REASONS[code] if code in _REASONS else f"status_{code}"


def is_model_failure(status: int) -> bool:
    """Whether the code says the state left the model's validity (codes 1-6)."""
    return 0 < int(status) < FIRST_TASK_CODE
