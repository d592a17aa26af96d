"""The README's quick start runs as printed and shows what its comments say."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_quick_start_runs_and_ilc_beats_pd():
    text = README.read_text()
    block = re.search(r"## Quick start\n\n```python\n(.*?)```", text, re.S).group(1)
    namespace: dict = {}
    exec(compile(block, "README.md quick start", "exec"), namespace)
    pd_errors, ilc_errors = namespace["pd_errors"], namespace["ilc_errors"]
    assert len(ilc_errors) == 6
    assert ilc_errors[0] == pd_errors[0]  # trial 0 is PD
    assert all(b < a for a, b in zip(ilc_errors, ilc_errors[1:]))
    assert ilc_errors[5] < pd_errors[0] / 5
    assert all(r.metrics["steps"] == 400 for r in namespace["ilc_runs"])  # full trials, slack counted
    # the numbers quoted in the comments are the ones it prints
    quoted = re.search(r"# \[([0-9.]+)\] \[([0-9., ]+)\]", block)
    assert abs(float(quoted.group(1)) - pd_errors[0]) < 5e-4
    for q, e in zip(quoted.group(2).split(","), ilc_errors):
        assert abs(float(q) - e) < 5e-4
