"""Compile the numba kernels the test suite uses once, in two processes side by side, before pytest starts.

``make test`` runs this first.  Why: on a fresh clone the suite's time is
mostly numba compilation, and pytest-xdist's two workers would each compile
the same kernels at the same time (numba's cache only helps a process that
starts compiling after another has saved).  Here one process compiles the
single-env and model kernels and the other the vector-env kernels, each once;
the workers then load them from the cache (``__pycache__``).  It only warms
the cache: a kernel it misses is compiled by the test that needs it, as before.

Usage: ``python tests/compile_kernels.py`` (both groups in parallel) or
``python tests/compile_kernels.py single|vector`` (one group).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

GROUPS = ("single", "vector")


def _hold(env) -> np.ndarray:
    """The gravity torque of the start state: an action that keeps every episode running."""
    u = env.unwrapped
    return u.model.gravity_vector(u.joint_reference.q[0]).astype(np.float32)


def compile_single() -> None:
    """Single envs (rigid and elastic, 6 and 9 inputs, a task env) and the models' single and batched calls."""
    import gymnasium as gym

    import cpmmc_gym  # noqa: F401  (registers the envs)
    from cpmmc_gym import CPMMCModel, CPMMCParams

    for kw in ({}, {"luffing": "actuated"}, {"cable": "elastic"}, {"cable": "elastic", "luffing": "actuated"}):
        env = gym.make("CPMMC-v0", **kw)
        env.reset(seed=0)
        a = _hold(env)
        for _ in range(3):
            env.step(a)
        env.close()
    env = gym.make("CPMMCTasks-v0")
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    env.close()
    for luffing in ("fixed", "actuated"):
        model = CPMMCModel(CPMMCParams(luffing=luffing))
        q = model.inverse_kinematics([10.0, 5.77, 6.0])
        v = 0 * q
        tau = model.gravity_vector(q)
        model.dynamics_terms(q, v)
        model.forward_dynamics(q, v, tau)
        model.step(q, v, tau, 0.01)
        Q, V, T = np.tile(q, (4, 1)), np.tile(v, (4, 1)), np.tile(tau, (4, 1))
        model.dynamics_terms(Q, V)
        model.forward_dynamics(Q, V, T)
        model.step(Q, V, T, 0.01)
        # the batch step's disturbance and payload variants (one kernel signature each)
        masses = np.full(4, 3000.0)
        model.step(Q, V, T, 0.02, n_substeps=3, payload_mass=masses)
        model.step(Q, V, T, 0.02, n_substeps=3, disturbance=np.zeros((4, 7, model.dof)), payload_mass=masses)
        model.step(Q, V, T, 0.02, n_substeps=3, disturbance=np.zeros((7, model.dof)), payload_mass=4000.0)
        model.step(q, v, tau, 0.02, n_substeps=3, disturbance=np.zeros((7, model.dof)), payload_mass=4000.0)
    # the elastic model's single and batched plant step (the batch runs the elastic chunk: with the elastic
    # 9-input single env, here rather than in the vector group, which the elastic chunk made the longer)
    model = CPMMCModel(CPMMCParams(cable="elastic"))
    s, tau = model.equilibrium_state(np.array([10.0, 5.77, 5.0]))
    model.plant_step(s, tau, 0.01)
    model.plant_step(type(s)(*(np.tile(a, (3, 1)) for a in s)), np.tile(tau, (3, 1)), 0.01)


def compile_vector() -> None:
    """Native vector envs (rigid 6 and 9 inputs, elastic, a task env)."""
    import cpmmc_gym  # noqa: F401  (registers the envs)
    from cpmmc_gym.envs import CPMMCVectorEnv

    task = {"task": "validation", "reference_preview": (0, 10, 25)}
    for kw in ({}, {"luffing": "actuated"}, {"cable": "elastic"}, task):
        env = CPMMCVectorEnv(2, **kw)
        env.reset(seed=0)
        a = np.tile(_hold(env), (2, 1)) if "task" not in kw else np.zeros((2,) + env.single_action_space.shape,
                                                                               np.float32)
        for _ in range(3):
            env.step(a)
        env.close()


def main(argv: list[str]) -> int:
    if argv:
        if argv[0] not in GROUPS:
            print(f"group must be one of {GROUPS}, got {argv[0]!r}", file=sys.stderr)
            return 2
        t = time.perf_counter()
        {"single": compile_single, "vector": compile_vector}[argv[0]]()
        print(f"compiled the {argv[0]} kernels in {time.perf_counter() - t:.0f} s")
        return 0
    procs = [subprocess.Popen([sys.executable, __file__, g]) for g in GROUPS]
    codes = [p.wait() for p in procs]
    return max(codes)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
