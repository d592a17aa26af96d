"""Tasks in the envs: where each trial's task comes from, and what the kernels need of it (docs/model.md s. 12.6).

An env built with ``task=`` runs a :class:`~cpmmc_gym.tasks.Task` per trial
instead of the one trial of its arguments:

* :class:`TaskSource` resolves the ``task`` argument (one ``Task``, a suite
  name, a suite file, a ``TaskSuite`` or a ``TaskDistribution``) and picks
  the task of each reset: a fixed task always, a fixed suite in order
  (env i of N takes tasks i, i + N, i + 2N, ... so that N envs cover the
  suite once in ``len / N`` trials each), a distribution by sampling the
  env's own ``np_random`` (every sample feasible, s. 12.3);
* :func:`task_tables` turns a task into what the env kernels read: the
  reference table, the disturbance table of the trial (repetitive part plus
  the task's seeded noise of trial j), the true plant's parameter vector,
  the true and the nominal load, the actuator dynamics (friction and lag,
  s. 13) and the observation noise.

``cpmmc_gym.tasks`` is imported only when an env is given a task, so
``import cpmmc_gym`` stays light.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..disturbances import sample_on_grid
from ..params import CPMMCParams

__all__ = ["TaskSource", "TaskTables", "task_tables", "TASK_DEFINED_ARGUMENTS"]

#: the fields of a task's ModelError that the actuator model (cpmmc_gym.actuators, s. 13) implements
ACTUATOR_FIELDS = ("slewing_coulomb_friction", "slewing_viscous_friction", "winch_coulomb_friction",
                   "winch_viscous_friction", "slewing_lag", "winch_lag", "cylinder_lag")

#: env arguments a task defines: with ``task=`` they must keep their defaults (the task's values are used)
TASK_DEFINED_ARGUMENTS = {
    "payload_mass": None,
    "duration": 4.0,
    "disturbance": "paper",
    "disturbance_noise_std": 0.0,
    "reference": None,
    "observation_noise_std": 0.0,
    "nominal_params": None,
    "actuator_dynamics": None,
}


def check_task_arguments(arguments: dict) -> None:
    """ValueError naming the first argument a task defines that was also given."""
    for name, default in TASK_DEFINED_ARGUMENTS.items():
        value = arguments.get(name, default)
        # the default itself, or an equal value of its type (not an array: == would be elementwise)
        if not (value is default or (type(value) is type(default) and value == default)):
            raise ValueError(f"{name} is defined by the task: with task= leave {name} at its default "
                             f"({default!r}); got {value!r}")


class TaskSource:
    """Where an env's tasks come from (see the module docstring).

    Parameters
    ----------
    spec : Task, TaskSuite, TaskDistribution or str
        One task; a suite or its name (``"train"``, ``"validation"``,
        ``"test"``, ``"paper"``) or a ``.json`` suite file; a distribution.
    params : CPMMCParams
        The env's plant parameters (geometry, luffing): the base of every
        task's nominal and true parameters, and what sampled tasks must be
        feasible for.
    """

    def __init__(self, spec: Any, params: CPMMCParams):
        from ..tasks import Task, TaskDistribution, TaskSuite, load_suite

        self.params = params
        self.distribution = None
        self.tasks: tuple = ()
        if isinstance(spec, (str, Path)):
            spec = load_suite(spec)
        if isinstance(spec, Task):
            self.name = "task"
            self.tasks = (spec,)
        elif isinstance(spec, TaskSuite):
            self.name = spec.name
            if spec.is_fixed:
                self.tasks = tuple(spec.tasks)
            else:
                self.distribution = spec.distribution
        elif isinstance(spec, TaskDistribution):
            self.name = "distribution"
            self.distribution = spec
        else:
            raise ValueError(
                "task must be a Task, a TaskSuite, a TaskDistribution, a suite name among "
                f"['train', 'validation', 'test', 'paper'] or a .json suite file; got {type(spec).__name__} {spec!r}")
        if self.distribution is None and not self.tasks:
            raise ValueError("task: the suite has no tasks")

    @property
    def is_fixed(self) -> bool:
        """Whether the tasks are a fixed list (a task or a frozen suite), not sampled."""
        return self.distribution is None

    def __len__(self) -> int:
        return len(self.tasks)

    @property
    def max_duration(self) -> float:
        """The longest trial the source can give [s] (the envs size their buffers by it)."""
        if self.distribution is not None:
            return float(self.distribution.duration[1])
        return max(float(t.duration) for t in self.tasks)

    def pick(self, rng: np.random.Generator, env_index: int, count: int, num_envs: int = 1,
             requested: int | None = None):
        """The task of env ``env_index``'s ``count``-th trial (0, 1, ...) since the last seeded reset.

        ``requested`` (``options={"task": i}``) picks task i of a fixed
        source; a distribution samples ``rng`` (feasible for ``params``).
        Returns ``(task, index)``, index the task's position in the suite
        (-1 for a sampled task).
        """
        if requested is not None:
            if self.distribution is not None:
                raise ValueError("options['task'] picks a task of a fixed suite; this env samples a distribution")
            return self.tasks[requested], requested
        if self.distribution is not None:
            return self.distribution.sample(rng, self.params), -1
        i = (env_index + count * num_envs) % len(self.tasks)
        return self.tasks[i], i

    def check_requested(self, value) -> int:
        """``options['task']`` as an index into the fixed tasks (ValueError naming the range)."""
        n = len(self.tasks)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < max(n, 1) \
                or self.distribution is not None:
            what = f"an integer in [0, {n})" if self.distribution is None else "not given (the env samples tasks)"
            raise ValueError(f"options['task'] must be {what}, got {value!r}")
        return int(value)


@dataclass(frozen=True)
class TaskTables:
    """What the env kernels read of one task's trial (arrays sized to the env's longest trial).

    Attributes
    ----------
    task : Task
    index : int
        The task's position in its suite (-1 if sampled).
    n_steps : int
        K of this trial.
    ref_table : (K_max + 1, w) float64
        The reference table; rows past K repeat row K (never stepped into).
    path : CartesianPath
        The task's desired load path.
    joint_reference : JointReference
        The path on this trial's grid (k = 0..K).
    dist_table : (rows(K_max), dof) float64
        The disturbance at every RK4 stage time; past K zero.
    plant_vector : (n_params,) float64
        The true plant's :meth:`CPMMCParams.vector`.
    plant_mass, nominal_mass : float
        The true and the nominal load [kg].
    actuators : ActuatorDynamics
        Friction and lag of the true plant (s. 13).
    observation_noise_std : float
    rope : (3,) float64 or None
        The elastic plant's rope vector (the task's rope stiffness); None on the rigid plant.
    """

    task: Any
    index: int
    n_steps: int
    ref_table: np.ndarray
    path: Any
    joint_reference: Any
    dist_table: np.ndarray
    plant_vector: np.ndarray
    plant_mass: float
    nominal_mass: float
    actuators: Any
    observation_noise_std: float
    rope: Any = None


def task_tables(setup, task, trial: int, index: int, max_steps: int) -> TaskTables:
    """The :class:`TaskTables` of ``task`` for trial ``trial`` of an env with this :class:`TrialSetup`.

    The task's nominal and true parameters are built on ``setup.params``
    (geometry and luffing of the env). A task with ``rope_stiffness`` (rope
    elasticity as model error) needs the elastic plant (``cable="elastic"``)
    and a stiffness at most the env's ``rope_stiffness``: the env chose its
    RK4 sub-steps for that rope's fastest mode (docs/model.md s. 10.7), and a
    softer rope's modes are slower (ValueError otherwise).
    """
    from ..actuators import ActuatorDynamics
    from ..trajectory import JointReference
    from .trial import reference_table

    base = setup.params
    me = task.model_error
    rope = setup.rope
    if me.rope_stiffness is not None:
        if not setup.elastic:
            raise ValueError(f"the task's rope_stiffness {me.rope_stiffness!r} N needs an env built with "
                             f"cable='elastic' (this env: cable={setup.cable!r})")
        if me.rope_stiffness > base.rope_stiffness:
            raise ValueError(
                f"the task's rope_stiffness {me.rope_stiffness!r} N exceeds the env's {base.rope_stiffness!r} N, "
                "for whose fastest mode the env chose its RK4 sub-steps: build the env with rope_stiffness >= "
                "the stiffest task's")
        rope = base.replace(rope_stiffness=me.rope_stiffness).rope_vector()
    dt = setup.dt
    K = task.n_steps(dt)
    if K > max_steps:
        raise ValueError(f"the task's duration {task.duration} s exceeds the env's longest trial "
                         f"{max_steps * dt:g} s")
    nominal = task.nominal_params(base)
    true = task.true_params(base)
    times = np.arange(K + 1) * dt
    path = task.build_path()
    jr = JointReference.from_path(setup.model, path, times)
    # phase k / K, not t / T: K dt / T may round to just above 1, outside the observation's bound
    table = reference_table(setup.model, jr, np.arange(K + 1) / K)
    ref = np.empty((max_steps + 1, table.shape[1]))
    ref[: K + 1] = table
    ref[K + 1 :] = table[K]
    dof = setup.model.dof
    d = task.disturbance
    values = sample_on_grid(d.repetitive(dof), K, dt, setup.n_substeps, dof)
    if d.has_noise:
        values = values + sample_on_grid(d.noise(dof, task.duration, int(trial) % 2**31), K, dt, setup.n_substeps,
                                         dof)
    rows = max_steps * 2 * setup.n_substeps + 1
    dist = np.zeros((rows, dof))
    dist[: values.shape[0]] = values
    actuators = ActuatorDynamics(**{name: getattr(me, name) for name in ACTUATOR_FIELDS})
    return TaskTables(
        task=task, index=int(index), n_steps=K, ref_table=ref, path=path, joint_reference=jr, dist_table=dist,
        # a writable copy, typed like the single env's own: a read-only one would compile a second
        # specialization of the whole env step tree (cold compile time)
        plant_vector=np.array(true.vector()), plant_mass=float(true.payload_mass),
        nominal_mass=float(nominal.payload_mass), actuators=actuators,
        observation_noise_std=float(task.observation_noise_std), rope=rope,
    )


def max_steps_of(source: TaskSource, dt: float) -> int:
    """The longest trial of ``source`` in control steps."""
    return int(math.ceil(source.max_duration / dt - 1e-9))
