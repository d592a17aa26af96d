"""Desired paths (eq. 97 and user paths) and their exact image in joint space."""

from __future__ import annotations

import numpy as np
import pytest

from cpmmc_gym import CPMMCModel, CPMMCParams, WorkspaceError
from cpmmc_gym.envs import CPMMCEnv
from cpmmc_gym.trajectory import FunctionPath, HelixPath, JointReference, WaypointPath

WAYPOINT_T = np.array([0.0, 1.0, 2.0, 3.0])
WAYPOINTS = np.array([[10.0, 5.77, 5.0], [10.5, 6.0, 6.5], [9.6, 5.5, 8.0], [10.0, 5.77, 9.0]])


def central_difference(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("path", [HelixPath(), WaypointPath(WAYPOINT_T, WAYPOINTS)], ids=["helix", "waypoints"])
def test_path_derivatives_match_finite_differences(path):
    t = np.linspace(0.05, 2.95, 37)
    np.testing.assert_allclose(path.velocity(t), central_difference(path.position, t), atol=1e-7)
    np.testing.assert_allclose(path.acceleration(t), central_difference(path.velocity, t), atol=1e-6)


def test_helix_is_eq97():
    t = np.array([0.0, 0.7, 3.3])
    expected = np.stack([np.sin(np.pi * t / 2) + 10, np.cos(np.pi * t / 2) + 5 / np.sin(np.pi / 3), 2 * t + 5], axis=1)
    np.testing.assert_allclose(HelixPath().position(t), expected, atol=1e-12)


def test_waypoint_path_passes_through_its_points_and_starts_and_ends_at_rest():
    path = WaypointPath(WAYPOINT_T, WAYPOINTS)
    np.testing.assert_allclose(path.position(WAYPOINT_T), WAYPOINTS, atol=1e-12)
    np.testing.assert_allclose(path.velocity(WAYPOINT_T[[0, -1]]), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "times, points, match",
    [
        ([0.0, 0.0, 1.0], np.zeros((3, 3)), "times"),
        ([0.0], np.zeros((1, 3)), "times"),
        ([0.0, 1.0], np.zeros((2, 2)), "points"),
        ([0.0, 1.0], np.array([[0.0, 0.0, np.nan], [1.0, 1.0, 1.0]]), "points"),
    ],
)
def test_waypoint_path_rejects_bad_input(times, points, match):
    with pytest.raises(ValueError, match=match):
        WaypointPath(times, points)


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_joint_reference_is_the_ik_of_the_path_and_consistent_with_the_jacobian(luffing):
    model = CPMMCModel(CPMMCParams(luffing=luffing))
    path = WaypointPath(WAYPOINT_T, WAYPOINTS)
    t = np.linspace(0.0, 3.0, 61)
    ref = JointReference.from_path(model, path, t)
    np.testing.assert_allclose(model.forward_kinematics(ref.q), path.position(t), atol=1e-9)
    np.testing.assert_allclose(model.load_velocity(ref.q, ref.q_dot), path.velocity(t), atol=1e-9)
    np.testing.assert_allclose(model.load_acceleration(ref.q, ref.q_dot, ref.q_ddot), path.acceleration(t), atol=1e-8)
    assert not ref.q.flags.writeable


def test_reference_leaving_the_workspace_names_the_time():
    model = CPMMCModel()
    high = FunctionPath(
        lambda t: np.stack([np.full_like(t, 10.0), np.full_like(t, 5.77), 5.0 + 10.0 * t], axis=-1),
        lambda t: np.tile([0.0, 0.0, 10.0], (t.size, 1)),
        lambda t: np.zeros((t.size, 3)),
    )
    with pytest.raises(WorkspaceError, match=r"t = 1\.[0-9]+ s"):
        JointReference.from_path(model, high, np.linspace(0.0, 2.0, 201))


def test_env_tracks_a_user_waypoint_path_with_its_own_reference():
    env = CPMMCEnv(reference=WaypointPath(WAYPOINT_T, WAYPOINTS), duration=3.0)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(info["load_reference"], WAYPOINTS[0], atol=1e-12)
    np.testing.assert_allclose(info["load_position"], WAYPOINTS[0], atol=1e-9)
    assert env.reference.P.shape == (301, 3)
    np.testing.assert_allclose(env.reference.P[-1], WAYPOINTS[-1], atol=1e-12)
