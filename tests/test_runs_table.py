"""training.runs_table: one row per run from what each run recorded; labels, sweeps, --append, bad input."""

from __future__ import annotations

import csv
import json

import pytest

from training.runs_table import COLUMNS, main


def _run(d, seed, score, command, sweep=None):
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps({
        "algorithm": "sac", "base": "pd", "seed": seed, "timesteps": 1000, "train_time_s": 12.345,
        "best_score": score, "best_timesteps": 500, "git_commit": "abc", "command": command}))
    if sweep:
        (d / "sweep_trial.json").write_text(json.dumps({"sweep": sweep, "configuration": "default", "seed": seed}))


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_rows_labels_and_append(tmp_path):
    _run(tmp_path / "sw/runs/default/s0", 0, 0.5, "cmd0", sweep="sw")
    _run(tmp_path / "sw/runs/default/s1", 1, 0.25, "cmd1", sweep="sw")
    _run(tmp_path / "lone", 3, 0.125, "cmd3")
    out = tmp_path / "t.csv"
    assert main([str(tmp_path / "sw"), str(tmp_path / "lone"), "--out", str(out)]) == 0
    rows = _read(out)
    assert [r["configuration"] for r in rows] == ["sw/default", "sw/default", "sac_pd"]
    assert [r["seed"] for r in rows] == ["0", "1", "3"]
    assert rows[1]["best_validation_score"] == "0.25" and rows[0]["train_time_s"] == "12.3"
    assert tuple(rows[0]) == COLUMNS
    # --append keeps the other rows and replaces a run already in the table (same command)
    main([f"SAC={tmp_path / 'lone'}", "--out", str(out), "--append"])
    rows = _read(out)
    assert [r["configuration"] for r in rows] == ["sw/default", "sw/default", "SAC"]


def test_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path / "missing"), "--out", str(tmp_path / "t.csv")])
    assert "missing: no such directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match="no run directory"):
        main([str(tmp_path / "empty"), "--out", str(tmp_path / "t.csv")])
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    _run(tmp_path / "r", 0, 1.0, "c")
    with pytest.raises(SystemExit):
        main([str(tmp_path / "r"), "--out", str(tmp_path / "bad.csv"), "--append"])
    assert "expected" in capsys.readouterr().err


def test_cpu_time_is_a_column_and_older_tables_are_extended(tmp_path):
    """A run's CPU time (issue 9's budget) is its own column; a table written before it existed is extended on
    --append, its old rows blank there."""
    from training.runs_table import OLD_COLUMNS

    out = tmp_path / "t.csv"
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=OLD_COLUMNS)
        w.writeheader()
        w.writerow({c: "x" for c in OLD_COLUMNS} | {"command": "old"})
    _run(tmp_path / "new", 0, 0.5, "new")
    summary = json.loads((tmp_path / "new/summary.json").read_text())
    (tmp_path / "new/summary.json").write_text(json.dumps({**summary, "train_cpu_time_s": 654.321}))
    main([str(tmp_path / "new"), "--out", str(out), "--append"])
    rows = _read(out)
    assert tuple(rows[0]) == COLUMNS
    assert [r["train_cpu_time_s"] for r in rows] == ["", "654.3"]
