"""Named layouts of every flat array the env kernels share: one definition each.

A record layout is a tuple of field names plus one compiled function that
gives their widths for a dof (e.g. :func:`observation_widths`): the one
definition.  Python code reads columns by name from the dict of slices
(:func:`observation_layout`, built by :func:`packed`); the numba kernels
take named views of the same fields (:func:`observation_views`).  The
scalar slots ``S_*`` and ``C_*`` are plain module-level integers
(compile-time constants for numba) taken from the name tables
:data:`STEP_SCALARS` and :data:`TASK_SETTINGS`.

Which half of the transition owns what (``docs/model.md`` s. 7-8):

* the **plant** (:mod:`cpmmc_gym.envs.plant`) owns the state and its record
  (:func:`state_record_layout`), and fills the plant columns of the step
  record (disturbance, tensions, lateral forces, powers, and the scalars
  ``min_tension`` and ``max_lateral_force``);
* the **task** (:mod:`cpmmc_gym.envs.task`) owns the reference table
  (:func:`reference_layout`), the observation (:func:`observation_layout`),
  the settings (:data:`TASK_SETTINGS`) and the other step-record columns
  (applied tau, reward terms, load error, status code, flags).
"""

from __future__ import annotations

from numba import njit

from .._jit import JIT_OPTIONS

#: numba options of the env's hot kernels (plant step, task, batch loops):
#: fastmath restricted to flags that keep NaN/Inf semantics ('contract',
#: 'reassoc', 'arcp', 'nsz'; never 'nnan'/'ninf'), so that the validity
#: checks (``math.isfinite``, comparisons with NaN) still see what they test.
ENV_JIT_OPTIONS = dict(cache=True, nogil=True, fastmath={"contract", "reassoc", "arcp", "nsz"}, error_model="numpy")
#: the small per-env helpers (element reads and writes of the batch arrays): inlined by numba, so that the
#: arrays they touch are the caller's variables; a call costs an atomic reference-count increment and
#: decrement per array argument, for a few loads or stores
ENV_INLINE_OPTIONS = dict(inline="always", **ENV_JIT_OPTIONS)
#: the per-env functions (one env's step, report and reset on the batch arrays), compiled without numba's
#: runtime (NRT), so with no reference counting.  With it, numba increments and decrements the count of
#: every array argument of a call, and of every array argument of an inlined helper, each an atomic
#: operation on a counter that both threads' chunks share: over a hundred per env and step in the
#: observation alone (measured: the observation 257 -> 185 ns per env without them).  These functions
#: allocate no array and return none, which is what a function without the runtime may do: one that
#: made an array, or received a new one from a callee, would leak it.  (``_nrt`` is numba's own option
#: for this, a private one: its name starts with an underscore.)
ENV_NO_REFCOUNT_OPTIONS = dict(_nrt=False, **ENV_JIT_OPTIONS)
#: :data:`ENV_NO_REFCOUNT_OPTIONS`, inlined by LLVM where called (``forceinline``): compiled once, where
#: numba's own inlining (:data:`ENV_INLINE_OPTIONS`) types and inlines the callee again at every call,
#: seconds of compilation in a caller that writes out many calls (the observation's per-entry helpers).
#: Pass a callee's index as ``np.int64(j)``, not a literal: numba compiles one variant per literal value,
#: and LLVM folds the index back into a constant once it has inlined the callee.
ENV_LLVM_INLINE_OPTIONS = dict(forceinline=True, **ENV_NO_REFCOUNT_OPTIONS)

__all__ = [
    "ENV_INLINE_OPTIONS",
    "ENV_LLVM_INLINE_OPTIONS",
    "ENV_NO_REFCOUNT_OPTIONS",
    "packed",
    "width",
    "OBSERVATION_FIELDS",
    "REFERENCE_FIELDS",
    "STEP_RECORD_FIELDS",
    "STATE_RECORD_FIELDS",
    "observation_layout",
    "observation_size",
    "reference_layout",
    "state_record_layout",
    "step_record_layout",
    "info_record_layout",
    "log_step64_layout",
    "log_step32_layout",
    "STEP_SCALARS",
    "TASK_SETTINGS",
]


def packed(fields: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Consecutive slices of the ``(name, width)`` fields, in order."""
    out, start = {}, 0
    for name, n in fields:
        out[name] = slice(start, start + n)
        start += n
    return out


def width(layout: dict[str, slice]) -> int:
    """Length of an array with this layout (the end of its last slice)."""
    return max(s.stop for s in layout.values())


# ------------------------------------------------------------------ task side
OBSERVATION_FIELDS = (
    "joint_error", "joint_velocity_error", "q", "qdot", "load_position_error", "load_velocity_error", "phase",
)


@njit(**JIT_OPTIONS)
def observation_widths(dof):
    """Widths of the :data:`OBSERVATION_FIELDS`, in order."""
    return (dof, dof, dof, dof, 3, 3, 1)


@njit(**JIT_OPTIONS)
def observation_views(obs, dof):
    """Views of an observation vector, in the order of :data:`OBSERVATION_FIELDS`."""
    w = observation_widths(dof)
    a0 = w[0]
    a1 = a0 + w[1]
    a2 = a1 + w[2]
    a3 = a2 + w[3]
    a4 = a3 + w[4]
    a5 = a4 + w[5]
    return obs[0:a0], obs[a0:a1], obs[a1:a2], obs[a2:a3], obs[a3:a4], obs[a4:a5], obs[a5 : a5 + w[6]]


def observation_layout(dof: int) -> dict[str, slice]:
    """Named slices of the observation vector (the env's ``observation_structure``).

    ``joint_error`` e = q_d - q, ``joint_velocity_error`` e_dot, ``q``,
    ``qdot``, ``load_position_error`` P_d - P [m], ``load_velocity_error``
    P_d_dot - P_dot [m/s] and ``phase`` t / T.
    """
    return packed(tuple(zip(OBSERVATION_FIELDS, observation_widths(dof))))


def observation_size(dof: int) -> int:
    """Length of the observation vector (4 dof + 7)."""
    return width(observation_layout(dof))


#: horizons [control steps] of the reference preview of the task envs (``CPMMCTasks-v0``): now, 0.1 s, 0.25 s
DEFAULT_PREVIEW_STEPS = (0, 10, 25)
#: the task observation's entries after the plain observation, per horizon h: q_d(k+h) - q_d(k), q_d_dot(k+h),
#: q_d_ddot(k+h) (3 dof each); then the integral of the joint error over the trial (dof) and the nominal load [t]
PREVIEW_FIELDS = ("preview_q", "preview_qdot", "preview_qddot")


def task_observation_layout(dof: int, preview_steps: tuple[int, ...]) -> dict[str, slice]:
    """Named slices of the task envs' observation: :func:`observation_layout`, then per horizon ``h`` of
    ``preview_steps`` the slices ``preview_q_h``, ``preview_qdot_h``, ``preview_qddot_h`` (dof each), then
    ``joint_error_integral`` (dof) and ``nominal_payload_mass`` (1, in tonnes).  Empty ``preview_steps``: the
    plain layout plus the integral and the load."""
    fields = tuple(zip(OBSERVATION_FIELDS, (dof, dof, dof, dof, 3, 3, 1)))
    for h in preview_steps:
        fields += tuple((f"{name}_{h}", dof) for name in PREVIEW_FIELDS)
    return packed(fields + (("joint_error_integral", dof), ("nominal_payload_mass", 1)))


REFERENCE_FIELDS = ("q", "qdot", "qddot", "P", "P_dot", "phase", "tension_per_kg")


@njit(**JIT_OPTIONS)
def reference_widths(dof):
    """Widths of the :data:`REFERENCE_FIELDS`, in order."""
    return (dof, dof, dof, 3, 3, 1, 3)


@njit(**JIT_OPTIONS)
def reference_views(row, dof):
    """Views of one reference row, in the order of :data:`REFERENCE_FIELDS`."""
    w = reference_widths(dof)
    a0 = w[0]
    a1 = a0 + w[1]
    a2 = a1 + w[2]
    a3 = a2 + w[3]
    a4 = a3 + w[4]
    a5 = a4 + w[5]
    return row[0:a0], row[a0:a1], row[a1:a2], row[a2:a3], row[a3:a4], row[a4:a5], row[a5 : a5 + w[6]]


def reference_layout(dof: int) -> dict[str, slice]:
    """Columns of a reference table, one row per control instant t_k, k = 0..K.

    q_d, q_d_dot, q_d_ddot (the joint image of the path, ``JointReference``),
    P_d, P_d_dot, the phase t_k / T and ``tension_per_kg``: the cable
    tensions per kilogram of payload that carry the load along the path on
    the rigid plant, T_i / m from Newton on the load (the rigid model's
    inverse dynamics, -tau_l / m; exact because the cable rows see the load
    alone, docs/model.md s. 9.1).  The elastic plant's reset stretches its
    ropes by them and its trial metrics divide by them (quasi-static tension).  The task kernel reads it for the
    observation and the envs report its row k in ``info`` (``q_desired``,
    ``qdot_desired``, ``qddot_desired``, ``load_reference``).  A vector env
    holds R such tables, (R, K + 1, width), and env i reads table
    ``ref_index[i]`` (one path for all, or one per env).
    """
    return packed(tuple(zip(REFERENCE_FIELDS, reference_widths(dof))))


#: Per-step scalars at the tail of a step record (slot ``S_<NAME>``).  The
#: plant fills ``min_tension`` (smallest cable tension over the step's RK4
#: stage times [N]), ``max_lateral_force`` [N] and ``rope_slack``; the task the others.
STEP_SCALARS = (
    "reward",
    "reward_tracking",
    "reward_effort",
    "reward_lateral",
    "load_error",
    "min_tension",
    "code",
    "slack",
    "action_clipped",
    "max_lateral_force",
    "rope_slack",
    "reward_slewing",
)
S_REWARD = STEP_SCALARS.index("reward")
S_R_TRACK = STEP_SCALARS.index("reward_tracking")
S_R_EFFORT = STEP_SCALARS.index("reward_effort")
S_R_LATERAL = STEP_SCALARS.index("reward_lateral")
S_LOAD_ERROR = STEP_SCALARS.index("load_error")
S_MIN_TENSION = STEP_SCALARS.index("min_tension")
S_CODE = STEP_SCALARS.index("code")
S_SLACK = STEP_SCALARS.index("slack")
S_CLIPPED = STEP_SCALARS.index("action_clipped")
S_MAX_LATERAL = STEP_SCALARS.index("max_lateral_force")
#: filled by the plant: 1 if a rope was slack during the step (elastic plant: slack at the step's end or
#: a snap within it), else 0 (always 0 on the rigid plant, whose slack is a tension below ``min_tension``)
S_ROPE_SLACK = STEP_SCALARS.index("rope_slack")
#: the slewing-tracking reward term (appended last so that the older slots keep their places)
S_R_SLEWING = STEP_SCALARS.index("reward_slewing")
N_SCALARS = len(STEP_SCALARS)

#: The task's settings vector (slot ``C_<NAME>``): reward weights and scales,
#: termination rules, and the control step with its RK4 sub-steps.
TASK_SETTINGS = (
    "w_track",
    "w_effort",
    "w_lateral",
    "track_scale",
    "lateral_scale",
    "min_tension",
    "max_load_error",
    "terminate_on_slack",
    "dt",
    "n_substeps",
    "w_slewing",
    "slewing_tracking_scale",
)
C_W_TRACK = TASK_SETTINGS.index("w_track")
C_W_EFFORT = TASK_SETTINGS.index("w_effort")
C_W_LATERAL = TASK_SETTINGS.index("w_lateral")
C_TRACK_SCALE = TASK_SETTINGS.index("track_scale")
C_LATERAL_SCALE = TASK_SETTINGS.index("lateral_scale")
C_MIN_TENSION = TASK_SETTINGS.index("min_tension")
C_MAX_LOAD_ERROR = TASK_SETTINGS.index("max_load_error")
C_TERMINATE_ON_SLACK = TASK_SETTINGS.index("terminate_on_slack")
C_DT = TASK_SETTINGS.index("dt")
C_N_SUBSTEPS = TASK_SETTINGS.index("n_substeps")
C_W_SLEWING = TASK_SETTINGS.index("w_slewing")
C_SLEWING_TRACKING_SCALE = TASK_SETTINGS.index("slewing_tracking_scale")
N_SETTINGS = len(TASK_SETTINGS)


STEP_RECORD_FIELDS = ("tau", "tau_disturbance", "cable_tensions", "lateral_forces", "actuator_powers", "scalars")


@njit(**JIT_OPTIONS)
def step_record_widths(dof):
    """Widths of the :data:`STEP_RECORD_FIELDS`, in order."""
    return (dof, dof, 3, 3, dof, N_SCALARS)


@njit(**JIT_OPTIONS)
def step_record_views(rec, dof):
    """Views of a step record, in the order of :data:`STEP_RECORD_FIELDS`."""
    w = step_record_widths(dof)
    a0 = w[0]
    a1 = a0 + w[1]
    a2 = a1 + w[2]
    a3 = a2 + w[3]
    a4 = a3 + w[4]
    return rec[0:a0], rec[a0:a1], rec[a1:a2], rec[a2:a3], rec[a3:a4], rec[a4 : a4 + w[5]]


def step_record_layout(dof: int) -> dict[str, slice]:
    """Columns of a step record (a row of the trial log): what happened during one step.

    ``tau`` (applied, after clipping), ``tau_disturbance`` (at the step's
    start), ``cable_tensions``, ``lateral_forces`` [N], ``actuator_powers``
    [W], and ``scalars`` (the :data:`STEP_SCALARS` slots).
    """
    return packed(tuple(zip(STEP_RECORD_FIELDS, step_record_widths(dof))))


# ----------------------------------------------------------------- plant side
#: The rigid-cable plant's state record.  The layout belongs to the plant: a
#: plant whose state holds more (elastic cables: the load's own position and
#: velocity) defines its own, keeping the names ``q``, ``qdot`` and
#: ``load_position`` that the envs read.
STATE_RECORD_FIELDS = ("q", "qdot", "load_position")


@njit(**JIT_OPTIONS)
def state_record_widths(dof):
    """Widths of the :data:`STATE_RECORD_FIELDS`, in order."""
    return (dof, dof, 3)


@njit(**JIT_OPTIONS)
def state_record_views(rec, dof):
    """Views of a state record, in the order of :data:`STATE_RECORD_FIELDS`."""
    w = state_record_widths(dof)
    return rec[0 : w[0]], rec[w[0] : w[0] + w[1]], rec[w[0] + w[1] : w[0] + w[1] + w[2]]


def state_record_layout(dof: int) -> dict[str, slice]:
    """Columns of a plant's state record: q, q_dot and the load position P (both plants)."""
    return packed(tuple(zip(STATE_RECORD_FIELDS, state_record_widths(dof))))


#: The names of the plants (``CPMMCParams.cable``) and the width of each one's state array: the kernel state
#: is (2, W) per env (the vector env: (2, W, N)), row 0 the positions and row 1 their rates.  Rigid: W = dof,
#: rows q and q_dot (the load follows from q by forward kinematics).  Elastic (docs/model.md s. 10.1):
#: W = dof + 3, rows (q, P) and (q_dot, P_dot), the load's position and velocity being state.
PLANT_STATE_FIELDS = {"rigid": ("q",), "elastic": ("q", "P")}


def plant_state_width(dof: int, cable: str) -> int:
    """W of the (2, W) kernel state of plant ``cable`` (:data:`PLANT_STATE_FIELDS`)."""
    if cable not in PLANT_STATE_FIELDS:
        raise ValueError(f"cable must be one of {sorted(PLANT_STATE_FIELDS)}, got {cable!r}")
    return dof + (3 if cable == "elastic" else 0)


def plant_state_layout(dof: int, cable: str) -> dict[str, slice]:
    """Columns of each row of the kernel state: ``q`` (and ``P`` on the elastic plant)."""
    return packed(tuple(zip(PLANT_STATE_FIELDS[cable], (dof, 3))))


#: The rope record of a step, filled by the elastic plant (zeros on the rigid one): per rope the stretch
#: delta_i = d_i - l_i at the step's end [m] (<= 0: slack), the peak tension over the step's sub-step grid [N]
#: and the number of snap events (slack -> taut between two grid points) in the step.  The tension at the
#: step's end is the step record's ``cable_tensions``.
ROPE_RECORD_FIELDS = ("rope_stretch", "rope_peak_tension", "rope_snaps")


@njit(**JIT_OPTIONS)
def rope_record_widths(dof):
    """Widths of the :data:`ROPE_RECORD_FIELDS`, in order."""
    return (3, 3, 3)


@njit(**JIT_OPTIONS)
def rope_record_views(rec, dof):
    """Views of a rope record, in the order of :data:`ROPE_RECORD_FIELDS`."""
    return rec[0:3], rec[3:6], rec[6:9]


def rope_record_layout(dof: int) -> dict[str, slice]:
    """Columns of the rope record (:data:`ROPE_RECORD_FIELDS`)."""
    return packed(tuple(zip(ROPE_RECORD_FIELDS, rope_record_widths(dof))))


# ------------------------------------------------------------------ env side
#: Scalars of an env's info record after the step and desired-state fields.
INFO_EXTRA_FIELDS = ("t", "payload_mass", "episode_max_load_error", "constraint_tension_margin")
I_T = 0
I_PAYLOAD_MASS = 1
I_EPISODE_MAX_LOAD_ERROR = 2
I_TENSION_MARGIN = 3
N_INFO_EXTRAS = len(INFO_EXTRA_FIELDS)

#: The float64 info record of one env after a step: the state record, the
#: step record, the desired state at the new k (q_d, q_d_dot, q_d_ddot, P_d)
#: the :data:`INFO_EXTRA_FIELDS` (slot ``I_<NAME>``) and the rope record.  Every float entry of
#: ``info`` is a view of it (``CPMMCEnv``: a (W,) row; ``CPMMCVectorEnv``: (N, W)).
INFO_RECORD_FIELDS = ("state", "step", "desired", "extras", "ropes")


@njit(**JIT_OPTIONS)
def info_record_widths(dof):
    """Widths of the :data:`INFO_RECORD_FIELDS`, in order."""
    return (2 * dof + 3, 3 * dof + 6 + N_SCALARS, 3 * dof + 3, N_INFO_EXTRAS, 9)


@njit(**JIT_OPTIONS)
def info_record_views(rec, dof):
    """Views of an info record: state record, step record, desired (q_d, q_d_dot, q_d_ddot, P_d), extras, ropes."""
    w = info_record_widths(dof)
    a0 = w[0]
    a1 = a0 + w[1]
    a2 = a1 + w[2]
    a3 = a2 + w[3]
    return rec[0:a0], rec[a0:a1], rec[a1:a2], rec[a2:a3], rec[a3 : a3 + w[4]]


def info_record_layout(dof: int) -> dict[str, slice]:
    """Named columns of the info record, by their ``info`` key.

    ``q``, ``qdot``, ``load_position``; the step record's ``tau_applied``,
    ``tau_disturbance``, ``cable_tensions``, ``lateral_forces``,
    ``actuator_powers`` and its scalars (``scalars``, the :data:`STEP_SCALARS`
    slots); ``q_desired``, ``qdot_desired``, ``qddot_desired``,
    ``load_reference``; then ``t``, ``payload_mass``,
    ``episode_max_load_error``, ``constraint_tension_margin``; then the rope
    record's ``rope_stretch``, ``rope_peak_tension``, ``rope_snaps``.
    """
    sw = state_record_widths(dof)
    pw = step_record_widths(dof)
    fields = (
        ("q", sw[0]), ("qdot", sw[1]), ("load_position", sw[2]),
        ("tau_applied", pw[0]), ("tau_disturbance", pw[1]), ("cable_tensions", pw[2]), ("lateral_forces", pw[3]),
        ("actuator_powers", pw[4]), ("scalars", pw[5]),
        ("q_desired", dof), ("qdot_desired", dof), ("qddot_desired", dof), ("load_reference", 3),
    ) + tuple((name, 1) for name in INFO_EXTRA_FIELDS) + tuple(zip(ROPE_RECORD_FIELDS, rope_record_widths(dof)))
    out = packed(fields)
    assert width(out) == sum(info_record_widths(dof))
    return out


#: The trial log keeps, per step, the state record (float64: q, q_dot and P;
#: the ILC and the metrics take joint errors of 1e-4 rad from them, which
#: float32 would cut to 3 digits) and two step records.  Float64: the applied
#: tau (the ILC's memory), the disturbance, the tensions, the powers (the log
#: states T = -(tau_l + d_l) and p = tau q_dot to 1e-12, tests/test_env.py) and
#: the reward (equal to the returned one).  Float32: the lateral forces (a
#: diagnostic; metrics to 7 digits) and the slack flag (0 or 1, exact).
#: The elastic plant's log has the rope record too (float64 stretch and peak tension, float32 snap counts,
#: exact): :data:`ELASTIC_LOG_STEP64_FIELDS`, :data:`ELASTIC_LOG_STEP32_FIELDS`, after the common columns.
LOG_STEP64_FIELDS = ("tau", "tau_disturbance", "cable_tensions", "actuator_powers", "reward")
LOG_STEP32_FIELDS = ("lateral_forces", "slack")
ELASTIC_LOG_STEP64_FIELDS = LOG_STEP64_FIELDS + ("rope_stretch", "rope_peak_tension")
ELASTIC_LOG_STEP32_FIELDS = LOG_STEP32_FIELDS + ("rope_snaps",)


@njit(**JIT_OPTIONS)
def log_step64_widths(dof):
    """Widths of the :data:`LOG_STEP64_FIELDS`, in order."""
    return (dof, dof, 3, dof, 1)


@njit(**JIT_OPTIONS)
def log_step32_widths(dof):
    """Widths of the :data:`LOG_STEP32_FIELDS`, in order."""
    return (3, 1)


def log_step64_layout(dof: int, cable: str = "rigid") -> dict[str, slice]:
    """Columns of the trial log's float64 step record (:data:`LOG_STEP64_FIELDS`; elastic: :data:`ELASTIC_LOG_STEP64_FIELDS`)."""
    if cable == "elastic":
        return packed(tuple(zip(ELASTIC_LOG_STEP64_FIELDS, log_step64_widths(dof) + (3, 3))))
    return packed(tuple(zip(LOG_STEP64_FIELDS, log_step64_widths(dof))))


def log_step32_layout(dof: int, cable: str = "rigid") -> dict[str, slice]:
    """Columns of the trial log's float32 step record (:data:`LOG_STEP32_FIELDS`; elastic: :data:`ELASTIC_LOG_STEP32_FIELDS`)."""
    if cable == "elastic":
        return packed(tuple(zip(ELASTIC_LOG_STEP32_FIELDS, log_step32_widths(dof) + (3,))))
    return packed(tuple(zip(LOG_STEP32_FIELDS, log_step32_widths(dof))))
