"""Shared fixtures: both model variants, sample load positions around the
paper's helix (eq. 97), random joint velocities, and an independent numpy
implementation of the geometry of docs/model.md s. 1 (used as the reference, so the
tests check physics against physics rather than the code against itself).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmmc_gym import CPMMCModel, CPMMCParams

VARIANTS = ("fixed", "actuated")
CENTRE_Y = 5.0 / math.sin(math.pi / 3.0)


# ----------------------------------------------------------------- helix
def helix(t):
    """P_d(t), P_d_dot(t), P_d_ddot(t) of eq. 97 (t scalar or array)."""
    t = np.asarray(t, dtype=float)
    w = math.pi / 2.0
    P = np.stack([np.sin(w * t) + 10.0, np.cos(w * t) + CENTRE_Y, 2.0 * t + 5.0], axis=-1)
    Pd = np.stack([w * np.cos(w * t), -w * np.sin(w * t), 2.0 + 0.0 * t], axis=-1)
    Pdd = np.stack([-w * w * np.sin(w * t), -w * w * np.cos(w * t), 0.0 * t], axis=-1)
    return P, Pd, Pdd


def sample_points(seed: int = 12345, n_random: int = 16) -> np.ndarray:
    """9 points on the helix (t = 0, 0.5, ..., 4) plus random points within 1.5 m
    horizontally of the helix and Z in [4, 14]."""
    rng = np.random.default_rng(seed)
    P_helix = helix(np.linspace(0.0, 4.0, 9))[0]
    t = rng.uniform(0.0, 4.0, n_random)
    base = helix(t)[0]
    r = 1.5 * np.sqrt(rng.uniform(0.0, 1.0, n_random))
    a = rng.uniform(0.0, 2.0 * math.pi, n_random)
    P_rand = np.column_stack([base[:, 0] + r * np.cos(a), base[:, 1] + r * np.sin(a), rng.uniform(4.0, 14.0, n_random)])
    return np.vstack([P_helix, P_rand])


def velocity_scale(dof: int) -> np.ndarray:
    """Typical joint-velocity magnitudes: 0.05 rad/s slewing, 0.5 m/s cables, 0.1 m/s cylinders."""
    return np.r_[[0.05] * 3, [0.5] * 3, [0.1] * (dof - 6)]


def random_qdot(rng: np.random.Generator, dof: int, n: int | None = None) -> np.ndarray:
    shape = (dof,) if n is None else (n, dof)
    return rng.standard_normal(shape) * velocity_scale(dof)


# ---------------------------------------------- independent numpy geometry
def ref_theta(params: CPMMCParams, lc):
    """theta(l_c), closed form of docs/model.md s. 1: arccos(k/R) - alpha."""
    ls, f, h = params.cylinder_pivot_distance, params.cylinder_foot_offset, params.cylinder_foot_height
    k = (ls**2 + f**2 + h**2 - np.asarray(lc) ** 2) / (2.0 * ls)
    R = math.hypot(f, h)
    return np.arccos(k / R) - math.atan2(h, f)


def ref_cylinder_length(params: CPMMCParams, theta):
    """l_c(theta), eq. 5."""
    ls, f, h = params.cylinder_pivot_distance, params.cylinder_foot_offset, params.cylinder_foot_height
    return np.sqrt(ls**2 + f**2 + h**2 - 2.0 * ls * (f * np.cos(theta) - h * np.sin(theta)))


REF_O = lambda D: np.array([[0.0, 0.0, 0.0], [D, 0.0, 0.0], [D / 2.0, D * math.sqrt(3.0) / 2.0, 0.0]])  # noqa: E731
REF_PSI = np.radians([30.0, 150.0, -90.0])


def ref_thetas(params: CPMMCParams, q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if params.luffing == "fixed":
        return np.full(3, params.luffing_angle)
    return ref_theta(params, q[6:9])


def ref_tips(params: CPMMCParams, q) -> np.ndarray:
    """Boom tips A_i = B_i + L cos(theta) u_i + L sin(theta) e_z, B_i = O_i - s u_i (docs/model.md s. 1)."""
    q = np.asarray(q, dtype=float)
    O = REF_O(params.crane_spacing)
    th = ref_thetas(params, q)
    ang = REF_PSI + q[0:3]
    u = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(3)])
    B = O - params.boom_foot_offset * u
    L = params.boom_length
    return B + L * np.cos(th)[:, None] * u + L * np.sin(th)[:, None] * np.array([0.0, 0.0, 1.0])


def ref_headings(q) -> np.ndarray:
    ang = REF_PSI + np.asarray(q, dtype=float)[0:3]
    return np.column_stack([np.cos(ang), np.sin(ang), np.zeros(3)])


# -------------------------------------------------------------- fixtures
@pytest.fixture(scope="session", params=VARIANTS)
def model(request) -> CPMMCModel:
    return CPMMCModel(CPMMCParams(luffing=request.param))


@pytest.fixture(scope="session")
def points() -> np.ndarray:
    return sample_points()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(2015)


@pytest.fixture
def configs(model, points, rng) -> np.ndarray:
    """IK configurations of the sample points plus the same ones with the booms
    slewed off the load (phi perturbed) and the cables/cylinders changed a little:
    general states, not only on the IK manifold."""
    q = model.inverse_kinematics(points)
    qp = q.copy()
    qp[:, 0:3] += rng.uniform(-0.1, 0.1, (len(q), 3))
    qp[:, 3:6] += rng.uniform(-0.3, 0.3, (len(q), 3))
    if model.dof == 9:
        qp[:, 6:9] += rng.uniform(-0.1, 0.1, (len(q), 3))
    model.forward_kinematics(qp)  # all still valid
    return np.vstack([q, qp])
