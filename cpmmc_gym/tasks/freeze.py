"""Regenerate the frozen suites: ``python -m cpmmc_gym.tasks.freeze [--check]`` (docs/model.md s. 12.5).

Draws ``validation`` and ``test`` from their seed sequences
(:func:`cpmmc_gym.tasks.suites.generate_suite`), checks that they share no
task with each other or with the training streams of seeds 0-9
(:func:`~cpmmc_gym.tasks.suites.check_disjoint`), and writes
``cpmmc_gym/tasks/data/{validation,test}.json``. With ``--check`` it writes
nothing and exits with status 1 if a shipped file differs from what the
current code generates.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .suites import SUITE_SPAWN_KEYS, check_disjoint, generate_suite, suite_json

#: where the frozen suites are shipped (package data)
DATA_DIR = Path(__file__).resolve().parent / "data"


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m cpmmc_gym.tasks.freeze", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped files, write nothing")
    args = parser.parse_args(argv)
    suites = {name: generate_suite(name) for name in SUITE_SPAWN_KEYS}
    check_disjoint(suites)
    status = 0
    for name, tasks in suites.items():
        target = DATA_DIR / f"{name}.json"
        text = suite_json(name, tasks)
        if args.check:
            same = target.is_file() and target.read_text() == text
            print(f"{target}: {'up to date' if same else 'DIFFERS from the current code'}")
            status |= 0 if same else 1
        else:
            DATA_DIR.mkdir(exist_ok=True)
            target.write_text(text)
            print(f"wrote {target} ({len(tasks)} tasks)")
    return status


if __name__ == "__main__":
    sys.exit(main())
