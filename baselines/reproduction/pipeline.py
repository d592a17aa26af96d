"""One whole reproduction: the configurations, then the studies, into the dict written as ``metrics.json``."""

from __future__ import annotations

import math
import os
import sys
from dataclasses import asdict, dataclass

from ..generalisation import git_metadata
from . import studies
from .claims import checks
from .configs import COMPARE_TRIAL, CONFIGURATIONS, ENV_KWARGS, PAYLOADS
from .runs import run_configuration

#: Trial length of the paper's runs [s] (the helix of docs/model.md s. 7).
TRIAL_DURATION = 4.0
#: ``--quick``: trial length [s] and ILC trials of the smoke run (comparisons at its only trial, 0).
QUICK_DURATION, QUICK_TRIALS = 0.2, 1

#: What ``metrics.json`` holds, for a reader of the file.
SCHEMA = (
    "configurations.<name>.payloads.<kg>.ilc.<metric> is a list over trials (trial 0 first); "
    ".pd.<metric> is the single PD trial's value. Maxima are over the trial of |.|: joint errors "
    "[rad, m], velocity errors [rad/s, m/s], lateral forces and cable tensions [N] (tension = -winch "
    "force incl. disturbance), powers |tau q_dot| [W] of the applied control, max_abs_torque [N m, N]. "
    "On the elastic plant (settings.cable = 'elastic') the tensions are the ropes' at each step's end (>= 0), "
    "and each run adds .rope (rope_stiffness [N], rope_damping, winch_mass [kg], n_substeps) and per trial, per "
    "rope: slack_duration [s], snap_events, peak_dynamic_tension [N] (over the sub-steps), quasi_static_tension "
    "[N] (the rigid plant's along the reference), dynamic_amplification (peak / quasi-static), with "
    "total_snap_events, max_peak_dynamic_tension and max_dynamic_amplification."
)


@dataclass(frozen=True)
class RunSettings:
    """How much to run: seed of each experiment's first reset, ILC trials per run, trial length [s],
    the trial compared with PD, and whether this is the ``--quick`` smoke run (no studies)."""

    seed: int
    n_trials: int
    duration: float
    compare: int
    quick: bool = False

    def __post_init__(self) -> None:
        for name in ("seed", "n_trials", "compare"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise TypeError(f"{name} must be an int, got {value!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.n_trials < 1:
            raise ValueError(f"n_trials must be >= 1, got {self.n_trials}")
        if not 0 <= self.compare < self.n_trials:
            raise ValueError(f"compare must be in [0, n_trials - 1] = [0, {self.n_trials - 1}], got {self.compare}")
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and d > 0):
            raise ValueError(f"duration must be a finite number of seconds > 0, got {d!r}")

    @classmethod
    def full(cls, seed: int, n_trials: int) -> RunSettings:
        """The paper's runs; ``n_trials`` must exceed :data:`~.configs.COMPARE_TRIAL`."""
        if n_trials <= COMPARE_TRIAL:
            raise ValueError(f"n_trials must be > {COMPARE_TRIAL} (the paper's comparisons are at trial "
                             f"{COMPARE_TRIAL}), got {n_trials}")
        return cls(seed, n_trials, TRIAL_DURATION, COMPARE_TRIAL)

    @classmethod
    def smoke(cls, seed: int) -> RunSettings:
        """The ``--quick`` smoke run: one short ILC trial, comparisons at trial 0."""
        return cls(seed, QUICK_TRIALS, QUICK_DURATION, 0, quick=True)

    def total_trials(self) -> int:
        """Trials of the whole run, for a progress bar."""
        main = len(CONFIGURATIONS) * len(PAYLOADS) * (self.n_trials + 1)
        return main + (0 if self.quick else studies.study_trials(self.n_trials))


def run_configurations(run: RunSettings, bar=None) -> tuple[dict, dict]:
    """Every configuration of :data:`~.configs.CONFIGURATIONS`.  Returns ({name: summary}, {name: logs})."""
    summaries, logs = {}, {}
    for name, cfg in CONFIGURATIONS.items():
        if bar is not None:
            bar.set_postfix_str(name)
        summaries[name], logs[name] = run_configuration(cfg, run.n_trials, run.seed, run.duration, bar)
    return summaries, logs


def run_studies(summaries: dict, run: RunSettings, bar=None) -> dict:
    """The sensitivity, slack and long-run studies of ``plant`` (empty lists in the smoke run)."""
    out = {"sensitivity": [], "slack_study": [], "long_run": []}
    if run.quick:
        return out
    args = (run.n_trials, run.seed, run.duration, run.compare, bar)
    for key, label, study in (("sensitivity", "sensitivity", lambda: studies.run_sensitivity(*args)),
                              ("slack_study", "slack study",
                               lambda: studies.run_slack_study(summaries["plant"], *args)),
                              ("long_run", "long run", lambda: studies.run_long(run.seed, run.duration, bar))):
        if bar is not None:
            bar.set_postfix_str(label)
        out[key] = study()
    return out


def numba_cache_state() -> str:
    """"cold" if any of the package's cached numba kernels was compiled in this process so far, else "warm".

    The report's timings mean different things in the two cases: a cold cache adds the one-off
    compilation of the kernels.
    """
    from numba.core.registry import CPUDispatcher

    compiled = sum(sum(obj.stats.cache_misses.values())
                   for name, module in list(sys.modules.items()) if name.split(".")[0] == "cpmmc_gym"
                   for obj in vars(module).values() if isinstance(obj, CPUDispatcher))
    return "cold" if compiled else "warm"


def build_metrics(command: str, run: RunSettings, summaries: dict, study_rows: dict) -> dict:
    """The dict of ``metrics.json`` (without the timings, added once the figures are drawn)."""
    return {
        "command": command,
        "seed": run.seed,
        "quick": bool(run.quick),
        "trials": run.n_trials,
        "compare_trial": run.compare,
        "duration_s": run.duration,
        "payloads_kg": list(PAYLOADS),
        "env_kwargs": ENV_KWARGS,
        "schema": SCHEMA,
        "configurations": {
            name: {"settings": asdict(cfg), "payloads": summaries[name], "checks": checks(summaries[name], run.compare)}
            for name, cfg in CONFIGURATIONS.items()
        },
        **study_rows,
        "cpu_count": os.cpu_count(),
        "numba_cache": numba_cache_state(),
        **git_metadata(),  # the code that made the results
    }
