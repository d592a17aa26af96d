"""Each kernel is compiled once per plant variant, whatever kind of value its caller passes.

numba compiles a kernel once per tuple of argument types, and two kinds of
argument make a new type out of the same value: a read-only array is another
type than a writable one, and a constant such as ``0`` or ``False`` is typed
``Literal[int](0)`` / ``Literal[bool](False)``, not int64 or bool.  Either
one compiles the kernel, and everything it calls, once more: seconds per
kernel on a fresh clone (``tests/compile_kernels.py``).  These tests fail if
a caller lets one in again.

They read what was compiled from numba's cache index as well as from this
process (a kernel called only by cached kernels shows no signature here).
The index holds what every process sharing the cache compiled from the
current source: a script of one's own that calls these kernels from numba
code with a literal, or the model's kernels directly with a read-only
array, fails them until ``make clean-cache``.  Calls from Python cannot make
a literal, and the suite passes no read-only array to these kernels.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from numba.core import types

import cpmmc_gym  # noqa: F401  (registers the envs)
from cpmmc_gym import CPMMCModel, CPMMCParams, batch, closed_form, elastic, elastic_batch, integrator, kinematics
from cpmmc_gym.envs import CPMMCVectorEnv, task, transition


def _read_only_at(dispatcher, positions):
    """The compiled signatures of ``dispatcher`` with a read-only array at one of ``positions``."""
    return [s for s in _compiled_signatures(dispatcher)
            if any(isinstance(s[i], types.Array) and not s[i].mutable for i in positions)]


def _compiled_signatures(dispatcher):
    """Every signature of ``dispatcher`` compiled from its current code: this process's and its cache's.

    A kernel called only by other kernels shows no signature in a process
    that loaded its callers from the cache; the cache's index lists what was
    compiled (keys: signature, target, the function's bytecode hash).
    """
    index = dispatcher._cache._cache_file._load_index()
    current = dispatcher._cache._index_key((), dispatcher.targetctx.codegen())[1:]
    return list(dispatcher.signatures) + [key[0] for key in index if key[1:] == current]


def _with_literals(dispatcher):
    """The compiled signatures of ``dispatcher`` with a literal argument."""
    return [s for s in _compiled_signatures(dispatcher) if any(isinstance(t, types.Literal) for t in s)]


def test_the_model_passes_read_only_inputs_to_its_kernels_as_writable_arrays():
    model = CPMMCModel(CPMMCParams())
    q = model.inverse_kinematics([10.0, 5.77, 6.0])
    v = np.zeros_like(q)
    tau = model.gravity_vector(q)
    Q, V, T = np.tile(q, (3, 1)), np.tile(v, (3, 1)), np.tile(tau, (3, 1))
    masses = np.full(3, 3000.0)
    dist = np.zeros((3, 3, model.dof))
    for a in (q, v, tau, Q, V, T, masses, dist):
        a.flags.writeable = False
    # single and batched calls, each with read-only state, force, masses and disturbance
    model.dynamics_terms(q, v)
    model.dynamics_terms(Q, V, payload_mass=masses)
    model.load_velocity(Q, V)
    model.forward_dynamics(Q, V, T, payload_mass=masses)
    model.step(q, v, tau, 0.01, disturbance=dist[0])
    model.step(Q, V, T, 0.01, payload_mass=masses)
    model.step(Q, V, T, 0.01, disturbance=dist, payload_mass=masses)
    model.step(Q[:1], V[:1], T[:1], 0.01, disturbance=dist[0])  # one disturbance broadcast to a batch of one
    # the elastic model's batch step, read-only state, force and disturbance
    elastic_model = CPMMCModel(CPMMCParams(cable="elastic"))
    s, tau_e = elastic_model.equilibrium_state(np.array([10.0, 5.77, 5.0]))
    S = type(s)(*(np.tile(a, (2, 1)) for a in s))
    T_e = np.tile(tau_e, (2, 1))
    d_e = np.zeros((3, elastic_model.dof))
    for a in (*S, T_e, d_e):
        a.flags.writeable = False
    elastic_model.plant_step(S, T_e, 0.01, n_substeps=1, disturbance=d_e)
    # the inputs of each kernel (the parameter vector, read-only by design, is not one)
    for dispatcher, inputs in (
        (batch.dynamics_terms_batch, (0, 1, 2)),
        (batch.load_kinematics_batch, (0, 1)),
        (kinematics.load_kinematics_kernel, (0, 1)),
        (closed_form.forward_dynamics_soa, (0, 1, 2, 3)),
        (integrator.rk4_step_kernel, (0, 1, 2, 3)),
        (integrator.rk4_step_soa, (0, 1, 2, 3, 4)),
        (elastic_batch.elastic_step_soa, (0, 1, 2, 3, 4, 5, 6)),
    ):
        assert _read_only_at(dispatcher, inputs) == [], dispatcher.py_func.__name__


def test_the_env_kernels_are_compiled_for_values_not_for_literal_constants():
    for kw in ({}, {"cable": "elastic"}):
        env = gym.make("CPMMC-v0", **kw)
        env.reset(seed=0)
        env.step(env.unwrapped.model.gravity_vector(env.unwrapped.joint_reference.q[0]).astype(np.float32))
        env.close()
        venv = CPMMCVectorEnv(2, **kw)
        venv.reset(seed=0)
        venv.step(np.zeros((2,) + venv.single_action_space.shape, np.float32))
        venv.close()
    model = CPMMCModel(CPMMCParams(cable="elastic"))
    s, tau = model.equilibrium_state(np.array([10.0, 5.77, 5.0]))
    model.plant_step(type(s)(*(np.tile(a, (2, 1)) for a in s)), np.tile(tau, (2, 1)), 0.01)
    for dispatcher in (closed_form.rk4_substep, elastic.rk4_substep, task.observe, transition.env_reset_one,
                       transition.env_step_one, integrator.fill_constants):
        assert _compiled_signatures(dispatcher), dispatcher.py_func.__name__  # it ran
        hint = " (or a script of one's own: see the module docstring)"
        assert _with_literals(dispatcher) == [], dispatcher.py_func.__name__ + hint
