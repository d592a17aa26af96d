"""The committed policy (results/generalisation/policy) is in the checkout, records its commit, loads, and tracks
far better than PD on test tasks.

Its committed per-task results (results/generalisation/load/test_per_task.csv) are reproduced exactly only by
the whole suite in one vector env (the observation noise is drawn across the envs), which takes too long for the
test suite; ``baselines.benchmark ct PPO+PD-load=results/generalisation/policy --suite test`` does that.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "results" / "generalisation" / "policy"

pytest.importorskip("stable_baselines3")


def test_committed_policy_is_complete_and_records_its_commit():
    cfg = json.loads((POLICY / "policy.json").read_text())
    assert (POLICY / cfg["model_file"]).is_file()
    assert len(cfg["git_commit"].removesuffix("-dirty")) == 40
    assert cfg["select_on"] == "validation"


def test_committed_policy_tracks_test_tasks_far_better_than_pd():
    from cpmmc_gym.suite_eval import run_suite
    from cpmmc_gym.tasks import load_suite

    tasks = list(load_suite("test").tasks[:2])
    policy = run_suite(f"policy:{POLICY}", tasks)
    pd = run_suite("pd", tasks)
    for r_policy, r_pd in zip(policy, pd):
        assert r_policy["termination_reason"] is None or r_policy["termination_reason"] == ""
        assert r_policy["max_load_error"] < 0.5 * r_pd["max_load_error"], (r_policy, r_pd)
