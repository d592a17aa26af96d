"""The paper reproduction script (baselines.reproduce_paper) in its --quick form, and its report."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

# baselines/ is a directory of scripts at the repository root, not part of the installed package
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from baselines import reproduce_paper  # noqa: E402
from baselines.report import PAPER, _rows_spec, comparison_rows  # noqa: E402

REQUIRED = (
    "max_load_error", "max_joint_error", "max_joint_velocity_error", "max_lateral_force", "max_cable_tension",
    "max_power", "slack_events",
)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert reproduce_paper.main(["--quick", "--out", str(out), "--seed", "3"]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_quick_run_writes_metrics_with_required_keys(quick_run):
    out, metrics = quick_run
    assert metrics["seed"] == 3 and metrics["quick"] is True
    assert set(metrics["configurations"]) == {"paper", "plant"}
    for cfg in metrics["configurations"].values():
        assert set(cfg["payloads"]) == {"3000", "7000", "10000"}
        for run in cfg["payloads"].values():
            for key in REQUIRED:
                assert key in run["ilc"], key
                assert key in run["pd"], key
                assert len(run["ilc"][key]) == metrics["trials"]  # one entry per trial
            assert len(run["ilc"]["max_joint_error"][0]) == 6 and len(run["pd"]["max_power"]) == 6
            assert "pd" in run["slack_events"] and "ilc" in run["slack_events"]
            assert run["ilc_trial0_minus_pd_max_abs_tau"] == 0.0  # ILC trial 0 is PD
        assert set(cfg["checks"]["ilc_error_falls_every_trial"]) == {"3000", "7000", "10000"}
        assert isinstance(cfg["checks"]["ilc_max_load_error_grows_with_payload"], bool)
    assert (out / "report.md").exists()
    assert len(list(out.glob("*.png"))) == 20


def test_report_fills_every_row(quick_run):
    out, metrics = quick_run
    rows = comparison_rows(metrics)
    assert len(rows) == len(_rows_spec()) == 51  # every number of MODEL.md s. 8
    for row in rows:
        assert len(row) == 4 + 2 * len(metrics["configurations"])
        assert all(cell.strip() and cell != "n/a" for cell in row), row
    text = (out / "report.md").read_text()
    section = text.split("## Every figure the paper reports, beside ours")[1].split("\n## ")[0]
    table = [line for line in section.splitlines() if line.startswith("| ") and "quantity" not in line]
    assert len(table) == 51
    for line in table:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        assert len(cells) == 8 and all(cells), line
    assert metrics["command"] in text and "seed 3" in text


def test_paper_values_cover_model_md():
    n = sum(len(v) for v in PAPER.values())
    assert n == 6 + 12 + 6 + 12 + 12 + 3


def test_too_few_trials_is_an_error(tmp_path):
    with pytest.raises(SystemExit):
        reproduce_paper.main(["--trials", "3", "--out", str(tmp_path)])
