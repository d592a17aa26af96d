"""Batched loops over the per-state kernels (serial).

The forward dynamics and the integrator have their own threaded,
vectorised batch kernels (:func:`cpmmc_gym.closed_form.forward_dynamics_soa`,
:func:`cpmmc_gym.integrator.rk4_step_soa`).

Each function loops over the leading axis and calls the one per-state kernel
of :mod:`cpmmc_gym.kinematics` / :mod:`cpmmc_gym.dynamics`; they hold no
equations of their own.  ``status`` receives one code per state.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._jit import JIT_OPTIONS
from .dynamics import dynamics_terms_kernel, potential_energy_kernel
from .kinematics import (
    WORK_ROWS,
    boom_tips_kernel,
    forward_kinematics_kernel,
    inverse_kinematics_kernel,
    lateral_force_kernel,
    load_kinematics_kernel,
)


@njit(**JIT_OPTIONS)
def boom_tips_batch(q, p, actuated, tips):
    for n in range(q.shape[0]):
        boom_tips_kernel(q[n], p, actuated, tips[n])


@njit(**JIT_OPTIONS)
def forward_kinematics_batch(q, p, actuated, P, status):
    tips = np.empty((3, 3))
    for n in range(q.shape[0]):
        status[n] = forward_kinematics_kernel(q[n], p, actuated, tips, P[n])


@njit(**JIT_OPTIONS)
def inverse_kinematics_batch(P, Pd, Pdd, p, actuated, q, qd, qdd, status):
    for n in range(P.shape[0]):
        status[n] = inverse_kinematics_kernel(P[n], Pd[n], Pdd[n], p, actuated, q[n], qd[n], qdd[n])


@njit(**JIT_OPTIONS)
def load_kinematics_batch(q, qdot, p, actuated, P, Pdot, J, Jdot, status):
    work = np.empty((WORK_ROWS, 9))
    for n in range(q.shape[0]):
        status[n] = load_kinematics_kernel(q[n], qdot[n], p, actuated, work, P[n], Pdot[n], J[n], Jdot[n])


@njit(**JIT_OPTIONS)
def dynamics_terms_batch(q, qdot, mass, p, actuated, M, C, G, P, Pdot, J, Jdot, status):
    work = np.empty((WORK_ROWS, 9))
    for n in range(q.shape[0]):
        status[n] = dynamics_terms_kernel(
            q[n], qdot[n], mass[n], p, actuated, work, M[n], C[n], G[n], P[n], Pdot[n], J[n], Jdot[n]
        )


@njit(**JIT_OPTIONS)
def potential_energy_batch(q, P, mass, p, actuated, V):
    for n in range(q.shape[0]):
        V[n] = potential_energy_kernel(q[n], P[n], mass[n], p, actuated)


@njit(**JIT_OPTIONS)
def lateral_forces_batch(q, tensions, p, actuated, out, status):
    tips = np.empty((3, 3))
    P = np.empty(3)
    for n in range(q.shape[0]):
        status[n] = forward_kinematics_kernel(q[n], p, actuated, tips, P)
        if status[n] == 0:
            lateral_force_kernel(q[n], P, tips, tensions[n], p, out[n])
