"""Summary metrics of one trial, the quantities the paper's figures plot (docs/model.md s. 6, 8).

One implementation, compiled and batched (:mod:`cpmmc_gym.metrics_kernel`): the envs summarise the trials
that end in their log buffers with :func:`batch_metrics`; :func:`trial_metrics` lays a dict log out as
such buffers (a batch of one) and calls the same core.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .metrics_kernel import (
    COLUMNS, FLOAT_METRICS, INT_METRIC_WIDTHS, INT_METRICS, batch_trial_metrics, batch_trial_metrics_threaded,
    float_metric_widths,
)

__all__ = ["trial_metrics", "rope_metrics", "headline", "batch_metrics", "log_columns", "LogColumns"]

#: the keys of a trial's metrics, in order (on the elastic plant followed by the rope keys)
_KEYS = ("steps", "max_joint_error", "max_joint_velocity_error", "max_load_error", "rms_load_error",
         "max_lateral_force", "max_cable_tension", "min_cable_tension", "max_power", "energy_used", "slack_steps")
_ROPE_KEYS = ("slack_duration", "snap_events", "total_snap_events", "peak_dynamic_tension",
              "max_peak_dynamic_tension", "quasi_static_tension", "dynamic_amplification",
              "max_dynamic_amplification")
#: the metrics that are (3,) or (dof,) lists; the others are scalars
_LIST_KEYS = frozenset({"max_joint_error", "max_joint_velocity_error", "max_lateral_force", "max_cable_tension",
                        "min_cable_tension", "max_power", "slack_duration", "snap_events", "peak_dynamic_tension",
                        "quasi_static_tension", "dynamic_amplification"})


@dataclass(frozen=True)
class LogColumns:
    """Where :func:`batch_metrics` finds its inputs in a set of log buffers (:func:`log_columns`)."""

    #: the first column of each of :data:`cpmmc_gym.metrics_kernel.COLUMNS` (-1: absent)
    cols: np.ndarray
    dof: int
    #: whether the buffers hold the elastic plant's rope records (and the metrics get the rope keys)
    elastic: bool


def log_columns(state: Mapping[str, slice], step64: Mapping[str, slice], step32: Mapping[str, slice],
                ref: Mapping[str, slice]) -> LogColumns:
    """The :class:`LogColumns` of log buffers with these layouts (named column slices).

    Parameters
    ----------
    state, step64, step32, ref : mapping of str to slice
        The columns of the state block (``q``, ``qdot``, ``load_position``), of the float64 step block
        (``cable_tensions``, ``actuator_powers``; elastic: ``rope_stretch``, ``rope_peak_tension``), of the
        float32 step block (``lateral_forces``, ``slack``; elastic: ``rope_snaps``) and of the reference
        table (``q``, ``qdot``, ``P``, ``tension_per_kg``): :mod:`cpmmc_gym.envs.layouts`.
    """
    blocks = {"state": state, "step64": step64, "step32": step32, "ref": ref}
    cols = np.array([blocks[b][name].start if name in blocks[b] else -1 for b, name in COLUMNS], dtype=np.int64)
    q = state["q"]
    return LogColumns(cols, q.stop - q.start, "rope_snaps" in step32)


def batch_metrics(columns: LogColumns, dt: float, envs: np.ndarray, n_state: np.ndarray, n_step: np.ndarray,
                  log_state: np.ndarray, log64: np.ndarray, log32: np.ndarray, ref: np.ndarray,
                  ref_index: np.ndarray, qs_scale: np.ndarray, threaded: bool = False) -> list[dict]:
    """The :func:`trial_metrics` of the trials in rows ``envs`` of a batch of log buffers, in one compiled call.

    Parameters
    ----------
    columns : LogColumns
        The buffers' columns (:func:`log_columns`).
    dt : float
        Control step [s].
    envs : (M,) int
        The buffer rows (envs) to summarise.
    n_state, n_step : (M,) int
        Each trial's instants (k + 1, >= 1) and steps (k).
    log_state : (>= k + 1, N, .) float64 (time major, as the envs' buffers)
    log64 : (>= k, N, .) float64
    log32 : (>= k, N, .) float32 or float64
        The envs' log buffers (:mod:`cpmmc_gym.envs.layouts`).
    ref : (R, >= k + 1, .) float64
        The reference tables; env ``i`` reads ``ref[ref_index[i]]``.
    ref_index : (N,) int
    qs_scale : (M,) float
        Each trial's plant load [kg]: the quasi-static tensions are the reference's ``tension_per_kg`` times
        it (elastic plant).
    threaded : bool
        Spread the trials over numba's threads (the native vector env; the same results).  Off by default:
        numba's thread pool is not fork-safe, and forked workers (Gymnasium's ``AsyncVectorEnv``) run this.

    Returns
    -------
    list of dict
        One :func:`trial_metrics` dict per trial of ``envs``.
    """
    envs = np.asarray(envs, dtype=np.int64)
    ref_index = np.asarray(ref_index, dtype=np.int64)
    # the compiled core indexes without wrap-around or bounds checks: every index checked here
    n_rows = log_state.shape[1]
    if envs.size:
        if envs.min() < 0 or envs.max() >= n_rows:
            raise ValueError(f"envs must be buffer rows in [0, {n_rows}), got {envs.min()} .. {envs.max()}")
        if ref_index.shape != (n_rows,):
            raise ValueError(f"ref_index must be ({n_rows},), one table per buffer row, got {ref_index.shape}")
        tables = ref_index[envs]
        if tables.min() < 0 or tables.max() >= ref.shape[0]:
            raise ValueError(f"ref_index must name reference tables in [0, {ref.shape[0]}), got "
                             f"{tables.min()} .. {tables.max()}")
    m, dof = envs.size, columns.dof
    out_f = np.empty((m, sum(float_metric_widths(dof))))
    out_i = np.empty((m, sum(INT_METRIC_WIDTHS)), dtype=np.int64)
    kernel = batch_trial_metrics_threaded if threaded else batch_trial_metrics
    kernel(envs, np.asarray(n_state, dtype=np.int64), np.asarray(n_step, dtype=np.int64), log_state, log64, log32,
           ref, ref_index, np.asarray(qs_scale, dtype=np.float64), columns.cols, dof,
           columns.elastic, float(dt), out_f, out_i)
    return _metric_dicts(out_f, out_i, dof, columns.elastic)


@lru_cache(maxsize=None)
def _plan(dof: int, rope: bool) -> tuple[tuple[str, ...], tuple[tuple[int, slice | int], ...], int]:
    """The metric keys in the dict's order; per key, its block (0: the float outputs, 1: the int outputs)
    and column (lists: a slice); and the column of ``valid_load_errors`` in the int outputs."""
    spans = {}
    for block, (names, widths) in enumerate(((FLOAT_METRICS, float_metric_widths(dof)),
                                             (INT_METRICS, INT_METRIC_WIDTHS))):
        start = 0
        for name, w in zip(names, widths):
            spans[name] = (block, slice(start, start + w) if name in _LIST_KEYS else start)
            start += w
    keys = _KEYS + (_ROPE_KEYS if rope else ())
    return keys, tuple(spans[key] for key in keys), spans["valid_load_errors"][1]


def _metric_dicts(out_f: np.ndarray, out_i: np.ndarray, dof: int, rope: bool) -> list[dict]:
    """The metric dicts (lists, floats and ints) of the core's output rows."""
    keys, columns, valid = _plan(dof, rope)
    for _ in range(int(np.count_nonzero(out_i[:, valid] == 0))):
        # numpy's nanmax and nanmean warn about an all-NaN load error
        warnings.warn("All-NaN slice encountered", RuntimeWarning, stacklevel=3)
        warnings.warn("Mean of empty slice", RuntimeWarning, stacklevel=3)
    # each key's values of all trials at once (one tolist per key, not per trial and key)
    values = [(out_i if block else out_f)[:, column].tolist() for block, column in columns]
    return [dict(zip(keys, row)) for row in zip(*values)]


def trial_metrics(log: Mapping, dt: float) -> dict:
    """Summarise a trial log (as produced by :class:`cpmmc_gym.envs.CPMMCEnv`).

    Parameters
    ----------
    log : dict of arrays
        ``q``, ``qdot``, ``q_desired``, ``qdot_desired`` (K+1, dof);
        ``load_position``, ``load_reference`` (K+1, 3); ``tau`` (K, dof);
        ``cable_tensions``, ``lateral_forces`` (K, 3); ``actuator_powers``
        (K, dof); ``slack`` (K,) bool.
    dt : float
        Control step [s].

    Returns
    -------
    dict
        ``max_joint_error`` (dof,) [rad, m]; ``max_joint_velocity_error``
        (dof,); ``max_load_error`` and ``rms_load_error`` [m];
        ``max_lateral_force`` (3,) [N] (absolute); ``max_cable_tension`` and
        ``min_cable_tension`` (3,) [N]; ``max_power`` (dof,) [W] (absolute);
        ``energy_used`` [J], the integral of sum_j |tau_j qdot_j|;
        ``slack_steps``, the number of control steps with a slack cable (a count of steps, not of events);
        ``steps``.  Lists, so the dict is JSON-ready.

        With the elastic plant's log keys (``rope_stretch``, ``rope_snaps``,
        ``rope_peak_tension``, ``quasi_static_tensions``, :func:`cpmmc_gym.envs.trial.build_trial_log`)
        also, per rope (3,): ``slack_duration`` [s], the time its rope is slack
        (stretch <= 0 at the end of a control step, times dt);
        ``snap_events`` (int), slack -> taut transitions on the sub-step grid;
        ``peak_dynamic_tension`` [N], the largest tension over every sub-step;
        ``quasi_static_tension`` [N], the largest tension the rigid plant needs
        to carry the load along the reference; ``dynamic_amplification``, the
        ratio of the two (the dynamic amplification factor, DAF: 1 for a rope
        that never exceeds what the planned motion needs on rigid cables); and
        the scalars ``total_snap_events``, ``max_peak_dynamic_tension`` [N] and
        ``max_dynamic_amplification``.
    """
    packed = _LoggedTrial(log)
    return batch_metrics(packed.columns, dt, _ROW0, packed.n_state, packed.n_step, packed.state, packed.step64,
                         packed.step32, packed.ref, _ROW0, _UNIT)[0]


def rope_metrics(log: Mapping, dt: float) -> dict:
    """The elastic plant's per-trial rope metrics (see :func:`trial_metrics`) of a log's rope keys
    (``rope_stretch``, ``rope_snaps``, ``rope_peak_tension``, ``quasi_static_tensions``)."""
    n = np.shape(log["rope_stretch"])[0]
    stub = {"q": np.zeros((1, 6)), "qdot": np.zeros((1, 6)), "q_desired": np.zeros((1, 6)),
            "qdot_desired": np.zeros((1, 6)), "load_position": np.zeros((1, 3)), "load_reference": np.zeros((1, 3)),
            "tau": np.zeros((n, 6)), "cable_tensions": np.zeros((n, 3)), "lateral_forces": np.zeros((n, 3)),
            "actuator_powers": np.zeros((n, 6)), "slack": np.zeros(n, dtype=bool)}
    stub.update({key: log[key] for key in _ROPE_LOG_KEYS})
    out = trial_metrics(stub, dt)
    return {key: out[key] for key in _ROPE_KEYS}


_ROW0 = np.zeros(1, dtype=np.int64)  # a batch of one: buffer row 0, reference table 0, load factor 1
_UNIT = np.ones(1)
_ROPE_LOG_KEYS = ("rope_stretch", "rope_snaps", "rope_peak_tension", "quasi_static_tensions")


class _LoggedTrial:
    """A dict log laid out as a batch of one env's log buffers, every block float64 (exact for the
    float32 columns of the envs' logs)."""

    def __init__(self, log: Mapping):
        q = np.asarray(log["q"])
        if q.ndim != 2 or q.shape[0] == 0:
            raise ValueError(f"log['q'] must be a (K + 1, dof) array with K + 1 >= 1, got shape {q.shape}")
        (n0, dof), n1 = q.shape, np.shape(log["tau"])[0]
        if dof not in (6, 9):  # the compiled core has a variant for each model (metrics_kernel._one_tile)
            raise ValueError(f"log['q'] must have 6 or 9 columns (the 6- or 9-input model), got {dof}")
        self.n_state, self.n_step = np.array([n0], dtype=np.int64), np.array([n1], dtype=np.int64)
        rope = "rope_snaps" in log
        state = {"q": q, "qdot": _checked(log, "qdot", n0, dof), "load_position": _checked(log, "load_position", n0, 3)}
        step64 = {"cable_tensions": _checked(log, "cable_tensions", n1, 3),
                  "actuator_powers": _checked(log, "actuator_powers", n1, dof)}
        # the slack flag as 1/0 (count_nonzero's truth); the snap counts cast to int64 as numpy casts them
        step32 = {"lateral_forces": _checked(log, "lateral_forces", n1, 3),
                  "slack": (_checked(log, "slack", n1) != 0)[:, None]}
        # the quasi-static tensions of steps 0..K-1 sit in reference rows 1..K (the envs' tension_per_kg)
        ref = {"q": _checked(log, "q_desired", n0, dof), "qdot": _checked(log, "qdot_desired", n0, dof),
               "P": _checked(log, "load_reference", n0, 3)}
        if rope:
            step64["rope_stretch"] = _checked(log, "rope_stretch", n1, 3)
            step64["rope_peak_tension"] = _checked(log, "rope_peak_tension", n1, 3)
            step32["rope_snaps"] = _checked(log, "rope_snaps", n1, 3).astype(np.int64)
            ref["tension_per_kg"] = np.vstack([np.zeros((1, 3)), _checked(log, "quasi_static_tensions", n1, 3)])
        # the log blocks time major (rows, 1, .) as the envs' buffers; the reference a (1, rows, .) table
        self.state, state_cols = _block(n0, state)
        self.step64, step64_cols = _block(n1, step64)
        self.step32, step32_cols = _block(n1, step32)
        ref_block, ref_cols = _block(max(n0, n1 + 1), ref)
        self.ref = np.ascontiguousarray(ref_block.transpose(1, 0, 2))
        self.columns = log_columns(state_cols, step64_cols, step32_cols, ref_cols)


def _checked(log: Mapping, key: str, rows: int, width: int | None = None) -> np.ndarray:
    """``log[key]`` as an array of shape (rows, width) ((rows,) if ``width`` is None); ValueError otherwise."""
    a = np.asarray(log[key])
    shape = (rows,) if width is None else (rows, width)
    if a.shape != shape:
        raise ValueError(f"log[{key!r}] must have shape {shape}, got {a.shape}")
    return a


def _block(rows: int, arrays: dict) -> tuple[np.ndarray, dict]:
    """A (rows, 1, .) float64 block of the 2-D ``arrays`` side by side (each from row 0), and their columns."""
    out = np.zeros((rows, 1, sum(a.shape[1] for a in arrays.values())))
    cols, start = {}, 0
    for name, a in arrays.items():
        out[: a.shape[0], 0, start : start + a.shape[1]] = a
        cols[name] = slice(start, start + a.shape[1])
        start += a.shape[1]
    return out, cols


def headline(metrics: dict) -> dict:
    """The headline numbers of a trial's :func:`trial_metrics` (scalars, for tables).

    ``max_load_error``, ``rms_load_error`` [m]; ``max_slewing_error`` [rad],
    ``max_cable_error`` [m] (and ``max_cylinder_error`` [m] with luffing
    cylinders): the max joint errors by group; ``max_lateral_force`` [N] and
    ``max_cable_tension`` [N] over the three cranes; ``peak_power`` [W] over
    the actuators; ``energy`` [J]; ``slack_steps``; on the elastic plant
    also ``slack_duration`` [s] (the longest of the three ropes'),
    ``snap_events`` (total), ``peak_dynamic_tension`` [N] and
    ``dynamic_amplification`` (the largest of the three).
    """
    e = np.asarray(metrics["max_joint_error"], dtype=float)
    out = {
        "max_load_error": metrics["max_load_error"],
        "rms_load_error": metrics["rms_load_error"],
        "max_slewing_error": float(e[:3].max()),
        "max_cable_error": float(e[3:6].max()),
    }
    if e.size > 6:
        out["max_cylinder_error"] = float(e[6:].max())
    out.update({
        "max_lateral_force": float(np.max(metrics["max_lateral_force"])),
        "max_cable_tension": float(np.max(metrics["max_cable_tension"])),
        "peak_power": float(np.max(metrics["max_power"])),
        "energy": metrics["energy_used"],
        "slack_steps": metrics["slack_steps"],
    })
    if "snap_events" in metrics:  # the elastic plant
        out.update({
            "slack_duration": float(np.max(metrics["slack_duration"])),
            "snap_events": metrics["total_snap_events"],
            "peak_dynamic_tension": metrics["max_peak_dynamic_tension"],
            "dynamic_amplification": metrics["max_dynamic_amplification"],
        })
    return out
