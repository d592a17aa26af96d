"""Named, frozen task suites: ``train``, ``validation``, ``test`` and ``paper`` (docs/model.md s. 12.5).

* ``train``: :data:`TRAIN`, the default :class:`TaskDistribution`, sampled
  from the env's generator at every reset;
* ``validation`` and ``test``: fixed lists of :data:`SUITE_SIZE` tasks drawn
  from the same distribution with seeds training never uses, shipped as
  ``cpmmc_gym/tasks/data/{validation,test}.json`` and regenerated bit for
  bit by ``python -m cpmmc_gym.tasks.freeze``;
* ``paper``: the paper's trial exactly (eq. 97 helix, 4 s, 3 t, eq. 98, no
  noise, no model error).

**Disjointness.** A training run seeds its generator with an integer ``s``:
``np.random.default_rng(s)``, as Gymnasium's ``reset(seed=s)`` does, whose
``SeedSequence`` has an empty spawn key. The suites draw from
``SeedSequence(SUITE_ENTROPY, spawn_key=(1,))`` (validation) and
``(2,)`` (test). NumPy mixes the spawn key into the entropy pool after the
entropy padded to four 32-bit words, so no integer seed below ``2**128``
gives either suite's stream. :func:`check_disjoint` checks, in addition, that
no suite task equals a task of the training streams of seeds 0-9.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .distribution import TaskDistribution
from .feasibility import CONTROL_DT, TENSION_MARGIN
from .paths import HelixParameters
from .task import DisturbanceSpec, ModelError, Task

__all__ = [
    "TRAIN",
    "SUITE_NAMES",
    "SUITE_SIZE",
    "SUITE_ENTROPY",
    "SUITE_SPAWN_KEYS",
    "TaskSuite",
    "paper_task",
    "suite_seed_sequence",
    "generate_suite",
    "suite_document",
    "suite_json",
    "training_stream",
    "check_disjoint",
    "load_suite",
    "tasks_from_json",
]

#: the training distribution (the ``train`` suite)
TRAIN = TaskDistribution()
#: every suite name :func:`load_suite` knows
SUITE_NAMES = ("train", "validation", "test", "paper")
#: tasks per frozen suite
SUITE_SIZE = 50
#: entropy of the frozen suites' seed sequences (an arbitrary fixed number, the paper's year and volume)
SUITE_ENTROPY = 2015_0082
#: spawn keys of the frozen suites; training streams have the empty key
SUITE_SPAWN_KEYS = {"validation": (1,), "test": (2,)}
#: training seeds whose streams :func:`check_disjoint` compares against, and tasks per stream
DISJOINT_SEEDS = tuple(range(10))
DISJOINT_TASKS_PER_SEED = 50
_FORMAT = "cpmmc-gym task suite"


@dataclass(frozen=True)
class TaskSuite:
    """A named suite: a fixed tuple of tasks, or (``train``) a distribution to sample.

    Attributes
    ----------
    name : str
    tasks : tuple of Task
        The fixed tasks; empty for ``train``.
    distribution : TaskDistribution or None
        The distribution of ``train``; None for a fixed suite.
    """

    name: str
    tasks: tuple[Task, ...] = ()
    distribution: TaskDistribution | None = None

    @property
    def is_fixed(self) -> bool:
        """Whether the suite is a fixed list of tasks (all but ``train``)."""
        return self.distribution is None

    def __len__(self) -> int:
        return len(self.tasks)

    def __iter__(self):
        return iter(self.tasks)

    def __getitem__(self, index: int) -> Task:
        return self.tasks[index]


def paper_task() -> Task:
    """The paper's trial: helix of eq. 97, 4 s, 3 t, the eq. 98 disturbance, no noise and no model error."""
    return Task(
        path=HelixParameters(),
        duration=4.0,
        payload_mass=3000.0,
        disturbance=DisturbanceSpec(amplitude_scale=1.0, frequency_scale=1.0, phase=0.0),
        observation_noise_std=0.0,
        model_error=ModelError(),
    )


def suite_seed_sequence(name: str) -> np.random.SeedSequence:
    """The seed sequence of the frozen suite ``name`` (``validation`` or ``test``)."""
    if name not in SUITE_SPAWN_KEYS:
        raise ValueError(f"name must be one of the frozen suites {sorted(SUITE_SPAWN_KEYS)}, got {name!r}")
    return np.random.SeedSequence(SUITE_ENTROPY, spawn_key=SUITE_SPAWN_KEYS[name])


def generate_suite(name: str) -> tuple[Task, ...]:
    """Draw the frozen suite ``name`` anew from :data:`TRAIN` (feasible for both luffing variants)."""
    rng = np.random.Generator(np.random.PCG64(suite_seed_sequence(name)))
    return tuple(TRAIN.sample(rng) for _ in range(SUITE_SIZE))


def suite_document(name: str, tasks: Sequence[Task]) -> dict:
    """The JSON document of a frozen suite: how it was made, then its tasks."""
    seq = suite_seed_sequence(name)
    return {
        "format": _FORMAT,
        "version": 1,
        "name": name,
        "generated_by": "python -m cpmmc_gym.tasks.freeze",
        "seed": {"entropy": int(seq.entropy), "spawn_key": list(seq.spawn_key)},
        "feasibility": {"luffing": ["fixed", "actuated"], "tension_margin": TENSION_MARGIN, "dt": CONTROL_DT},
        "distribution": TRAIN.to_dict(),
        "tasks": [t.to_dict() for t in tasks],
    }


def suite_json(name: str, tasks: Sequence[Task] | None = None) -> str:
    """The text of ``data/<name>.json``: :func:`suite_document` of ``tasks`` (default: generated anew)."""
    tasks = generate_suite(name) if tasks is None else tasks
    return json.dumps(suite_document(name, tasks), indent=1) + "\n"


def training_stream(seed: int, n: int, distribution: TaskDistribution = TRAIN) -> list[Task]:
    """The first ``n`` tasks a training run seeded with ``seed`` draws (``np.random.default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    return [distribution.sample(rng) for _ in range(n)]


def check_disjoint(suites: dict[str, Sequence[Task]], seeds: Iterable[int] = DISJOINT_SEEDS,
                   tasks_per_seed: int = DISJOINT_TASKS_PER_SEED) -> None:
    """Raise ValueError if two suites share a task or a suite task occurs in a training stream.

    Parameters
    ----------
    suites : dict of name -> tasks
    seeds, tasks_per_seed
        The training streams compared against (:func:`training_stream`).
    """
    owner: dict[Task, str] = {}
    for name, tasks in suites.items():
        for i, task in enumerate(tasks):
            other = owner.setdefault(task, f"{name}[{i}]")
            if other != f"{name}[{i}]":
                raise ValueError(f"suite task {name}[{i}] equals {other}")
    for seed in seeds:
        for k, task in enumerate(training_stream(seed, tasks_per_seed)):
            if task in owner:
                raise ValueError(f"suite task {owner[task]} equals task {k} of the training stream of seed {seed}")


def tasks_from_json(data, source: str = "JSON") -> tuple[Task, ...]:
    """Tasks of a suite document (:func:`suite_document`) or of a bare list of task dicts."""
    if isinstance(data, dict):
        if data.get("format") != _FORMAT or "tasks" not in data:
            raise ValueError(f"{source}: a suite file holds a list of tasks or a dict with "
                             f"'format': {_FORMAT!r} and 'tasks'")
        data = data["tasks"]
    if not isinstance(data, list) or not data:
        raise ValueError(f"{source}: expected a non-empty list of tasks")
    out = []
    for i, item in enumerate(data):
        try:
            out.append(Task.from_dict(item))
        except ValueError as exc:
            raise ValueError(f"{source}: task {i}: {exc}") from None
    return tuple(out)


def _frozen_suite(name: str) -> tuple[Task, ...]:
    text = resources.files("cpmmc_gym.tasks").joinpath("data", f"{name}.json").read_text()
    return tasks_from_json(json.loads(text), f"cpmmc_gym/tasks/data/{name}.json")


def load_suite(name_or_file: str | Path) -> TaskSuite:
    """A suite by name (``train``, ``validation``, ``test``, ``paper``) or from a JSON file of tasks.

    Parameters
    ----------
    name_or_file : str or Path
        A name of :data:`SUITE_NAMES`, or the path of a ``.json`` file holding a
        list of task dicts (:meth:`Task.to_dict`) or a suite document.

    Raises
    ------
    ValueError
        An unknown name (the message lists the known ones), a missing file or bad tasks.
    """
    text = str(name_or_file)
    if text == "train":
        return TaskSuite("train", (), TRAIN)
    if text == "paper":
        return TaskSuite("paper", (paper_task(),))
    if text in SUITE_SPAWN_KEYS:
        return TaskSuite(text, _frozen_suite(text))
    path = Path(text)
    if path.suffix.lower() == ".json" or isinstance(name_or_file, Path):
        if not path.is_file():
            raise ValueError(f"suite file {text!r} does not exist")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"suite file {text!r} is not valid JSON: {exc}") from None
        name = data.get("name", path.stem) if isinstance(data, dict) else path.stem
        return TaskSuite(str(name), tasks_from_json(data, text))
    raise ValueError(f"unknown suite {text!r}: the known suites are {list(SUITE_NAMES)}, "
                     "or give the path of a .json file of tasks")
