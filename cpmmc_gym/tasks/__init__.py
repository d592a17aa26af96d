"""Task definitions beyond the paper trial (issue 9; docs/model.md s. 12).

Not imported by ``import cpmmc_gym``: ``from cpmmc_gym.tasks import ...``.

* path families that fit the workspace (:mod:`.paths`);
* :class:`Task`, one trial with its disturbance, noise and model error (:mod:`.task`);
* :func:`check_feasibility`, the test every sampled task passes (:mod:`.feasibility`);
* :class:`TaskDistribution`, the seeded training distribution (:mod:`.distribution`);
* the named suites ``train``, ``validation``, ``test`` and ``paper`` (:mod:`.suites`),
  frozen by ``python -m cpmmc_gym.tasks.freeze``.
"""

from .distribution import TaskDistribution
from .feasibility import CONTROL_DT, TENSION_MARGIN, Feasibility, check_feasibility
from .paths import (
    WORKSPACE_HEIGHT_BAND,
    WORKSPACE_RADIUS,
    HelixFamily,
    HelixParameters,
    LiftFamily,
    LiftParameters,
    LiftPath,
    WaypointParameters,
    load_path_file,
    load_waypoints,
    path_parameters_from_dict,
    workspace_violation,
)
from .suites import SUITE_NAMES, TRAIN, TaskSuite, load_suite, paper_task
from .task import PHYSICAL_BOUNDS, DisturbanceSpec, ModelError, Task

__all__ = [
    "CONTROL_DT",
    "TENSION_MARGIN",
    "WORKSPACE_HEIGHT_BAND",
    "WORKSPACE_RADIUS",
    "PHYSICAL_BOUNDS",
    "HelixFamily",
    "HelixParameters",
    "LiftFamily",
    "LiftParameters",
    "LiftPath",
    "WaypointParameters",
    "path_parameters_from_dict",
    "load_path_file",
    "load_waypoints",
    "workspace_violation",
    "DisturbanceSpec",
    "ModelError",
    "Task",
    "Feasibility",
    "check_feasibility",
    "TaskDistribution",
    "TRAIN",
    "SUITE_NAMES",
    "TaskSuite",
    "load_suite",
    "paper_task",
]
