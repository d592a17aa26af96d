"""training.sweep: seeds x configurations as Ray Tune trials, resumable, gathered into the rliable table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: A tiny PPO run: two vector steps of 2 envs per rollout, one evaluation at the end.
TINY = {"algo": "ppo", "total-steps": 200, "n-envs": 2, "n-steps": 50, "batch-size": 50, "n-epochs": 1,
        "eval-freq": 100000, "checkpoint-freq": 100000, "no-tensorboard": True, "verbose": 0}


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_core_and_training_never_import_ray():
    r = _python("import sys, cpmmc_gym, training, training.stats; assert 'ray' not in sys.modules, 'ray imported'")
    assert r.returncode == 0, r.stderr


def test_without_ray_the_import_names_the_extra():
    r = _python("import sys; sys.modules['ray'] = None\n"
                "try:\n    import training.sweep\nexcept ImportError as e:\n    print(e)\nelse:\n    print('imported')")
    assert r.returncode == 0, r.stderr
    assert "'scale' extra" in r.stdout and "pip install -e '.[scale]'" in r.stdout


ray = pytest.importorskip("ray")
from training import sweep  # noqa: E402


def write(tmp_path, doc, name="tiny.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("doc, match", [
    ({"base": TINY, "seed": [0]}, r"unknown key\(s\) \['seed'\].*known"),
    ({"base": {**TINY, "total-stepz": 5}}, r"base: unknown train_residual option 'total-stepz'.*total-steps"),
    ({"base": {**TINY, "seed": 3}}, r"base.seed: set by the sweep"),
    ({"base": TINY, "seeds": -2}, r"seeds: a count must be >= 1, got -2"),
    ({"base": TINY, "seeds": [0, 0]}, r"seeds: repeated"),
    ({"base": TINY, "seeds": [0, -1]}, r"seeds: every seed must be >= 0"),
    ({"base": TINY, "grid": {"learning-rate": 0.1}}, r"grid.learning-rate: must be a non-empty list"),
    ({"base": TINY, "configurations": {"a": {"gamma": 2}}}, r"configuration 'a': .*--gamma: must be in \(0, 1\]"),
    ({"base": TINY, "stats": {"metric": "accuracy"}}, r"stats.metric: unknown 'accuracy'"),
    ({"base": TINY, "stats": {"bootstrap": 3}}, r"stats: unknown key\(s\) \['bootstrap'\]"),
])
def test_bad_configurations_name_the_key(tmp_path, doc, match):
    with pytest.raises(sweep.SweepError, match=match):
        sweep.load_config(write(tmp_path, doc))


def test_configurations_times_grid_and_their_arguments(tmp_path):
    cfg = sweep.load_config(write(tmp_path, {
        "name": "g", "base": TINY, "seeds": 3,
        "configurations": {"pd": {"base": "pd"}, "wide": {"base": "pd", "mass_range": [3000, 10000]}},
        "grid": {"learning-rate": [0.001, 0.0003]}}))
    assert cfg.labels == ["pd,learning-rate=0.001", "pd,learning-rate=0.0003", "wide,learning-rate=0.001",
                          "wide,learning-rate=0.0003"]
    assert cfg.seeds == [0, 1, 2]
    argv = cfg.argv("wide,learning-rate=0.0003", 2, Path("o"), cpus=1)
    assert argv[argv.index("--mass-range") + 1: argv.index("--mass-range") + 3] == ["3000", "10000"]
    assert argv[-4:] == ["--seed", "2", "--out", "o"]
    assert "--no-tensorboard" in argv and "--numba-threads" in argv and "True" not in argv
    assert sweep.trial_argv({"reward-weights": {"lateral": 0.1}, "no-progress": False}) == \
        ["--reward-weights", '{"lateral": 0.1}']


def test_workers_get_their_thread_share_and_the_code(tmp_path):
    kw = sweep.ray_init_kwargs(num_cpus=2, cpus_per_trial=1, numba_cache_dir=str(tmp_path))
    env = kw["runtime_env"]["env_vars"]
    assert env["NUMBA_NUM_THREADS"] == "1" and env["OMP_NUM_THREADS"] == "1"
    assert env["NUMBA_CACHE_DIR"] == str(tmp_path.resolve())
    assert env["PYTHONPATH"].split(":")[0] == str(ROOT)
    assert kw["num_cpus"] == 2 and "address" not in kw
    assert "num_cpus" not in sweep.ray_init_kwargs(address="auto")


def test_a_finished_run_directory_is_reported_not_retrained(tmp_path):
    cfg = sweep.load_config(write(tmp_path, {"base": TINY, "seeds": [4]}))
    run = tmp_path / "sw" / "runs" / "default" / "s4"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps({"best_score": 0.3, "timesteps": 200, "train_time_s": 1.0,
                                                  "final_evaluation": [{"max_load_error": 0.3},
                                                                       {"max_load_error": 0.5}]}))
    r = sweep._trial({"configuration": "default", "seed": 4}, cfg, str(tmp_path / "sw"), 1)
    assert r["final_worst_max_load_error"] == 0.5 and r["timesteps"] == 200
    assert json.loads((run / "sweep_trial.json").read_text()) == {"configuration": "default", "seed": 4,
                                                                  "sweep": "tiny"}


def test_resume_and_restart_guards(tmp_path):
    cfg = sweep.load_config(write(tmp_path, {"base": TINY, "seeds": 2}))
    with pytest.raises(sweep.SweepError, match="--resume: no Ray Tune experiment"):
        sweep.run_sweep(cfg, tmp_path / "none", resume=True)
    (tmp_path / "old" / "tune").mkdir(parents=True)
    with pytest.raises(sweep.SweepError, match="already holds a sweep; pass --resume"):
        sweep.run_sweep(cfg, tmp_path / "old")
    with pytest.raises(sweep.SweepError, match="num_cpus: must be >= cpus_per_trial"):
        sweep.run_sweep(cfg, tmp_path / "x", num_cpus=1, cpus_per_trial=2)


def test_cli_dry_run_lists_every_trial(tmp_path, capsys):
    path = write(tmp_path, {"base": TINY, "configurations": {"a": {}, "b": {"mass": 5000}}, "seeds": 2})
    out = sweep.main([str(path), "--dry-run", "--out", str(tmp_path / "sw")])
    assert len(out["trials"]) == 4
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and all(line.startswith("python -m training.train_residual ") for line in lines)
    assert f"--out {tmp_path / 'sw' / 'runs' / 'b' / 's1'}" in lines[-1]
    with pytest.raises(SystemExit):
        sweep.main([str(tmp_path / "missing.yaml")])


def test_tiny_sweep_on_local_ray_then_resume_reruns_nothing(tmp_path):
    """2 trials (1 configuration x 2 seeds, 200 PPO steps each) on a local 2-CPU Ray, then --resume."""
    path = write(tmp_path, {"name": "tiny", "base": TINY, "seeds": [0, 1],
                            "stats": {"allow_few_seeds": True, "reps": 1000, "curve_reps": 100}})
    cfg = sweep.load_config(path)
    out = tmp_path / "sweep"
    ray.init(**sweep.ray_init_kwargs(num_cpus=2, cpus_per_trial=1, verbose=0))  # one Ray for both runs
    try:
        result = sweep.run_sweep(cfg, out, verbose=0)
        runs = [out / "runs" / "default" / f"s{s}" for s in (0, 1)]
        for s, run in enumerate(runs):
            summary = json.loads((run / "summary.json").read_text())
            assert summary["seed"] == s and summary["timesteps"] == 200
            assert (run / "best" / "model.zip").is_file() and (run / "final" / "model.zip").is_file()
            assert (run / "evaluations.csv").is_file()
        assert [t["seed"] for t in result["trials"]] == [0, 1]
        table = result["stats"]["estimates"]
        assert len(table) == 1 and table[0]["n_runs"] == 2 and table[0]["few_seeds"]
        assert table[0]["ci_low"] <= table[0]["iqm"] <= table[0]["ci_high"]
        assert (out / "stats" / "iqm.csv").is_file() and (out / "stats" / "iqm.png").is_file()
        stamps = {p: p.stat().st_mtime_ns for run in runs for p in run.rglob("*") if p.is_file()}
        restats = sweep.SweepConfig.from_dict({"name": "tiny", "base": TINY, "seeds": [0, 1], "stats": {
            "allow_few_seeds": True, "reps": 500, "curve_reps": 50}})  # a new table, the same trials
        again = sweep.run_sweep(restats, out, resume=True, verbose=0)
        assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # no file of a finished trial rewritten
        assert sorted(p for run in runs for p in run.rglob("*") if p.is_file()) == sorted(stamps)
        assert again["stats"]["estimates"][0]["iqm"] == table[0]["iqm"]
        changed = sweep.SweepConfig.from_dict({"name": "tiny", "base": TINY, "seeds": [0, 1, 2]})
        with pytest.raises(sweep.SweepError, match="configuration differs"):
            sweep.run_sweep(changed, out, resume=True)
    finally:
        ray.shutdown()
