"""Task definitions of issue 9 (docs/model.md s. 12): families, tasks, feasibility, distribution, suites, path files.

Feasibility is checked against physics computed here: the cable lengths of
the IK solution against the tips of conftest's independent numpy geometry
(the load lies on the three spheres, below the tips), and the tensions from
Newton's law on the load, sum_i T_i (A_i - P)/|A_i - P| = m (P_ddot + g e_z),
solved with those tips.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import CENTRE_Y, helix, ref_tips

from cpmmc_gym import CPMMCParams
from cpmmc_gym.disturbances import PaperDisturbance
from cpmmc_gym.trajectory import HelixPath, JointReference, WaypointPath
from cpmmc_gym.tasks import (
    PHYSICAL_BOUNDS,
    TENSION_MARGIN,
    WORKSPACE_HEIGHT_BAND,
    DisturbanceSpec,
    HelixFamily,
    HelixParameters,
    LiftFamily,
    LiftParameters,
    ModelError,
    Task,
    TaskDistribution,
    WaypointParameters,
    check_feasibility,
    load_path_file,
    load_suite,
    paper_task,
)
from cpmmc_gym.tasks import suites as suites_module
from cpmmc_gym.model import CPMMCModel

DATA = Path(suites_module.__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def frozen():
    """The shipped validation and test suites."""
    return {name: load_suite(name).tasks for name in ("validation", "test")}


def newton_tensions(params: CPMMCParams, q: np.ndarray, P: np.ndarray, Pdd: np.ndarray) -> np.ndarray:
    """Cable tensions that give the load the acceleration Pdd: one 3x3 solve per grid point, tips from conftest."""
    m, g = params.payload_mass, params.gravity
    out = np.empty((len(q), 3))
    for k in range(len(q)):
        A = ref_tips(params, q[k])
        e = (A - P[k]) / np.linalg.norm(A - P[k], axis=1)[:, None]  # unit vectors load -> tip
        out[k] = np.linalg.solve(e.T, m * (Pdd[k] + np.array([0.0, 0.0, g])))
    return out


def independent_feasibility(task: Task, luffing: str, margin: float = TENSION_MARGIN) -> float:
    """Smallest T / (m g / 3) along the task; asserts the IK solution puts the load on the path."""
    true = task.true_params(CPMMCParams(luffing=luffing))
    path = task.build_path()
    t = task.times(0.01)
    P, Pdd = path.position(t), path.acceleration(t)
    assert (P[:, 2] > 0).all()
    q = CPMMCModel(true).inverse_kinematics(P)
    for k in range(0, len(t), 5):
        A = ref_tips(true, q[k])
        np.testing.assert_allclose(np.linalg.norm(P[k] - A, axis=1), q[k, 3:6], rtol=0, atol=1e-8)
        assert (P[k, 2] < A[:, 2]).all()  # hangs below every tip
    T = newton_tensions(true, q, P, Pdd)
    return float(T.min() / (true.payload_mass * true.gravity / 3.0))


# =========================================================================== sampling
def test_sampling_is_seeded_and_reproducible():
    d = TaskDistribution()
    assert d.sample(np.random.default_rng(7)) == d.sample(np.random.default_rng(7))
    rng1, rng2 = np.random.default_rng(11), np.random.default_rng(11)
    s1 = [d.sample(rng1) for _ in range(4)]
    s2 = [d.sample(rng2) for _ in range(4)]
    assert s1 == s2
    assert len(set(s1)) == 4  # a stream, not one task repeated
    assert d.sample(np.random.default_rng(12)) != s1[0]


@pytest.mark.parametrize("seed", [0, 1])
def test_every_sampled_task_passes_an_independent_feasibility_check(seed):
    rng = np.random.default_rng(seed)
    d = TaskDistribution()
    for _ in range(4):
        task = d.sample(rng)
        for luffing in ("fixed", "actuated"):
            assert independent_feasibility(task, luffing) >= TENSION_MARGIN


def test_newton_tensions_equal_the_models_inverse_dynamics():
    # the independent tension of this file is the model's T = -tau_l on a sampled task with model error
    task = TaskDistribution().sample(np.random.default_rng(3))
    true = task.true_params()
    model = CPMMCModel(true)
    ref = JointReference.from_path(model, task.build_path(), task.times())
    T_model = model.cable_tensions(model.inverse_dynamics(ref.q, ref.q_dot, ref.q_ddot))
    np.testing.assert_allclose(newton_tensions(true, ref.q, ref.P, ref.P_ddot), T_model, rtol=1e-8, atol=1e-6)


def test_the_check_rejects_what_physics_rejects():
    # the paper's helix 1.5x faster asks a cable to push (docs/model.md s. 12.3)
    fast = Task(path=HelixParameters(angular_rate=1.5 * math.pi / 2))
    result = check_feasibility(fast, CPMMCParams())
    assert not result.feasible and result.reason == "tension_margin"
    assert independent_feasibility(fast, "fixed") < 0  # Newton agrees: negative tension
    outside = Task(path=HelixParameters(start_height=17.0))  # rises above the 19.3 m tips
    assert check_feasibility(outside).reason == "outside_workspace"
    assert check_feasibility(paper_task()).feasible


def test_families_cover_their_stated_ranges():
    rng = np.random.default_rng(5)
    hf = HelixFamily()
    helices = [hf.sample(rng, 4.0) for _ in range(400)]
    radius = np.array([h.radius for h in helices])
    rate = np.array([abs(h.angular_rate) for h in helices])
    climb = np.array([h.climb_rate for h in helices])
    span = np.diff(hf.radius)[0]
    assert radius.min() < hf.radius[0] + 0.05 * span and radius.max() > hf.radius[1] - 0.05 * span
    assert rate.min() < hf.angular_rate[0] + 0.05 and rate.max() > hf.angular_rate[1] - 0.05
    assert climb.min() < -1.8 and climb.max() > 2.3
    assert 0.4 < np.mean([h.reversed for h in helices]) < 0.6
    lo, hi = hf.height_band
    for h in helices:  # the whole helix within the band, its axis within centre_offset of the centroid
        z_end = h.start_height + 4.0 * h.climb_rate
        assert lo - 1e-9 <= min(h.start_height, z_end) and max(h.start_height, z_end) <= hi + 1e-9
        assert math.hypot(h.centre_x - 10.0, h.centre_y - CENTRE_Y) <= hf.centre_offset[1] + 2e-3
    lf = LiftFamily()
    lifts = [lf.sample(rng, 5.0) for _ in range(400)]
    assert {p.vertical_mode for p in lifts} == {"lift", "hold", "descend"}
    assert {p.shape for p in lifts} == {"straight", "spline"}
    moves = np.array([math.dist(p.waypoints[0][:2], p.waypoints[-1][:2]) for p in lifts])
    assert moves.min() < 0.2 and moves.max() > 2.8
    for p in lifts:
        w = np.array(p.waypoints)
        assert (np.hypot(w[:, 0] - 10.0, w[:, 1] - CENTRE_Y) <= lf.workspace_radius + 2e-3).all()
        assert (w[:, 2] >= lo - 1e-9).all() and (w[:, 2] <= hi + 1e-9).all()
        assert 0.0 <= p.move_start < p.move_end <= 5.0
    hover = np.array([p.move_start + 5.0 - p.move_end for p in lifts]) / 5.0
    assert hover.min() < 0.02 and hover.max() > 0.35


def test_feasible_suites_contain_both_helix_senses_descents_and_holds(frozen):
    tasks = frozen["validation"] + frozen["test"]
    helices = [t.path for t in tasks if isinstance(t.path, HelixParameters)]
    lifts = [t.path for t in tasks if isinstance(t.path, LiftParameters)]
    assert {h.reversed for h in helices} == {True, False}
    assert {h.climb_rate < 0 for h in helices} == {True, False}
    assert {p.vertical_mode for p in lifts} == {"lift", "hold", "descend"}
    assert any(p.move_start > 0 or p.move_end < t.duration for t in tasks for p in [t.path]
               if isinstance(p, LiftParameters))  # hovering phases
    assert any(not t.model_error.is_exact for t in tasks)


# =========================================================================== paths
def test_lift_path_is_at_rest_outside_its_move_and_its_derivatives_are_exact():
    p = LiftParameters(waypoints=((9.0, 5.0, 4.0), (10.5, 6.5, 6.0), (11.0, 5.5, 9.0)), move_start=0.7, move_end=3.9)
    path = p.build()
    t = np.linspace(0.0, 5.0, 501)
    P, V, A = path.position(t), path.velocity(t), path.acceleration(t)
    rest = (t <= 0.7) | (t >= 3.9)
    np.testing.assert_allclose(P[t <= 0.7], np.broadcast_to(p.waypoints[0], P[t <= 0.7].shape), atol=1e-12)
    np.testing.assert_allclose(P[t >= 3.9], np.broadcast_to(p.waypoints[-1], P[t >= 3.9].shape), atol=1e-12)
    assert np.abs(V[rest]).max() < 1e-12 and np.abs(A[rest]).max() < 1e-12
    np.testing.assert_allclose(path.position([2.3]), [p.waypoints[1]], atol=1e-12)  # mid-move: the via point
    h = 1e-5
    tc = np.linspace(0.5, 4.1, 37)
    np.testing.assert_allclose((path.position(tc + h) - path.position(tc - h)) / (2 * h), path.velocity(tc), atol=1e-7)
    # the acceleration is continuous but not smooth at the move's ends and the spline's knots: O(h) there
    np.testing.assert_allclose((path.velocity(tc + h) - path.velocity(tc - h)) / (2 * h), path.acceleration(tc),
                               atol=1e-4)
    straight = LiftParameters(waypoints=((9.0, 5.0, 4.0), (11.0, 6.0, 8.0)), move_start=0.0, move_end=2.0).build()
    Ps = straight.position(np.linspace(0, 2, 21))
    d = (Ps - Ps[0]) / np.linalg.norm(Ps[-1] - Ps[0])
    np.testing.assert_allclose(np.cross(d, (Ps[-1] - Ps[0]) / np.linalg.norm(Ps[-1] - Ps[0])), 0.0, atol=1e-12)


def test_helix_parameters_build_the_papers_helix():
    path = HelixParameters().build()
    assert path == HelixPath()
    t = np.linspace(0, 4, 9)
    np.testing.assert_allclose(path.position(t), helix(t)[0], atol=1e-12)


# =========================================================================== tasks
def test_scaled_paper_disturbance_is_eq98_scaled_and_shifted():
    t = np.linspace(0.0, 4.0, 801)
    for dof in (6, 9):
        np.testing.assert_array_equal(DisturbanceSpec().repetitive(dof)(t), PaperDisturbance(dof=dof)(t))
    spec = DisturbanceSpec(amplitude_scale=3.0, frequency_scale=0.5, phase=0.4)
    d = spec.repetitive(6)(np.array([1.3]))[0]
    np.testing.assert_allclose(d[:3], 600.0 * math.sin(2.5 * 1.3 + 0.4) * (1 - math.exp(-1.3)), rtol=1e-14)
    np.testing.assert_allclose(d[3:], 300.0 * math.sin(10.0 * 1.3 + 0.4), rtol=1e-14)


def test_disturbance_noise_is_seeded_per_task_and_trial():
    spec = DisturbanceSpec(noise_std_slewing=100.0, noise_std_cable=50.0, noise_seed=42)
    t = np.linspace(0, 3, 301)
    a, b = spec.noise(6, 3.0, trial=0)(t), spec.noise(6, 3.0, trial=0)(t)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, spec.noise(6, 3.0, trial=1)(t))
    np.testing.assert_array_equal(spec.noise_std(9), [100.0] * 3 + [50.0] * 6)


def test_true_params_apply_the_model_error_to_the_nominal_model():
    task = Task(payload_mass=7000.0, model_error=ModelError(payload_mass_ratio=1.3, boom_mass_ratio=0.9,
                                                            turret_inertia_ratio=2.0, winch_lag=0.05))
    base = CPMMCParams(luffing="actuated")
    nominal, true = task.nominal_params(base), task.true_params(base)
    assert nominal == base.replace(payload_mass=7000.0)
    assert true.payload_mass == pytest.approx(9100.0) and true.boom_mass == pytest.approx(1800.0)
    assert true.turret_inertia == pytest.approx(8000.0) and true.luffing == "actuated"
    assert task.model_error.has_unmodelled_effects and not task.model_error.is_exact
    assert paper_task().true_params() == CPMMCParams()


def test_task_json_round_trip_is_exact(frozen):
    tasks = list(frozen["test"][:10]) + [
        paper_task(),
        Task(path=WaypointParameters(times=(0.0, 2.0, 4.0), points=((10, 5.8, 5), (11, 5.8, 7), (11, 6.5, 9))),
             model_error=ModelError(rope_stiffness=1.8e7)),
    ]
    for task in tasks:
        again = Task.from_dict(json.loads(json.dumps(task.to_dict())))
        assert again == task
    d = TaskDistribution(rope_stiffness=(1e7, 3e7), helix=HelixFamily(radius=(0.5, 1.0)))
    assert TaskDistribution.from_dict(json.loads(json.dumps(d.to_dict()))) == d


# =========================================================================== suites
def test_suites_sizes_and_disjointness(frozen):
    assert len(frozen["validation"]) >= 50 and len(frozen["test"]) >= 50
    assert not set(frozen["validation"]) & set(frozen["test"])
    assert len(set(frozen["validation"])) == len(frozen["validation"])
    for name in ("validation", "test"):  # the suites' streams are ones no integer training seed produces
        assert suites_module.suite_seed_sequence(name).spawn_key != ()
    suites_module.check_disjoint(frozen, seeds=(0, 1), tasks_per_seed=10)
    with pytest.raises(ValueError, match="equals"):
        suites_module.check_disjoint({"validation": frozen["validation"], "copy": frozen["validation"][3:4]},
                                     seeds=())
    with pytest.raises(ValueError, match="training stream of seed 0"):
        suites_module.check_disjoint({"leak": suites_module.training_stream(0, 2)[1:]}, seeds=(0,),
                                     tasks_per_seed=2)


def test_every_frozen_task_is_feasible(frozen):
    for tasks in frozen.values():
        for task in tasks:
            assert check_feasibility(task).feasible


def test_frozen_files_are_reproduced_by_the_current_code():
    for name in ("validation", "test"):
        assert suites_module.suite_json(name) == (DATA / f"{name}.json").read_text(), (
            f"{name}.json differs from what the code generates: run python -m cpmmc_gym.tasks.freeze")


def test_paper_and_train_suites():
    paper = load_suite("paper")
    assert len(paper) == 1 and paper.is_fixed
    task = paper[0]
    assert task.build_path() == HelixPath() and task.duration == 4.0 and task.payload_mass == 3000.0
    t = np.linspace(0, 4, 401)
    np.testing.assert_array_equal(task.disturbance.repetitive(6)(t), PaperDisturbance(dof=6)(t))
    assert not task.disturbance.has_noise and task.observation_noise_std == 0.0 and task.model_error.is_exact
    train = load_suite("train")
    assert not train.is_fixed and train.distribution == TaskDistribution()


def test_load_suite_reads_a_json_file_of_tasks(tmp_path, frozen):
    f = tmp_path / "mine.json"
    f.write_text(json.dumps([t.to_dict() for t in frozen["validation"][:3]]))
    suite = load_suite(str(f))
    assert suite.name == "mine" and suite.tasks == frozen["validation"][:3]


# =========================================================================== bad input
def test_unknown_suite_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown suite 'tset'.*'train', 'validation', 'test', 'paper'"):
        load_suite("tset")


def test_infeasible_distribution_names_the_parameter():
    too_fast = TaskDistribution(helix_probability=1.0, helix=HelixFamily(angular_rate=(8.0, 10.0)), max_tries=5)
    with pytest.raises(ValueError, match=r"most responsible is TaskDistribution\.helix\.angular_rate"):
        too_fast.sample(np.random.default_rng(0))
    too_wide = TaskDistribution(helix_probability=1.0, helix=HelixFamily(radius=(7.0, 8.0)), max_tries=5)
    with pytest.raises(ValueError, match=r"most responsible is TaskDistribution\.helix\.radius"):
        too_wide.sample(np.random.default_rng(0))
    # nominal parameters for which no load position is regular: the message blames them, not the ranges
    with pytest.raises(ValueError, match=r"the parameter responsible is the nominal CPMMCParams"):
        TaskDistribution(max_tries=3).sample(np.random.default_rng(0), nominal=CPMMCParams(singular_tolerance=0.99))
    with pytest.raises(ValueError, match=r"HelixFamily\.climb_rate"):
        TaskDistribution(helix_probability=1.0, helix=HelixFamily(climb_rate=(5.0, 6.0))).sample(np.random.default_rng(0))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: TaskDistribution(payload_mass=(5000.0, 1000.0)), r"TaskDistribution\.payload_mass"),
        (lambda: TaskDistribution(slewing_lag=(0.0, 5.0)), r"TaskDistribution\.slewing_lag.*\[0, 1\] s"),
        (lambda: HelixFamily(radius=(0.0, 1.0)), r"HelixFamily\.radius"),
        (lambda: LiftFamily(lateral_move=(0.0, 7.0)), r"LiftFamily\.lateral_move"),
        (lambda: LiftFamily(height_change=(20.0, 30.0)), r"LiftFamily\.height_change"),
        (lambda: Task(duration=-1.0), r"Task\.duration"),
        (lambda: ModelError(payload_mass_ratio=10.0), r"ModelError\.payload_mass_ratio.*\[0.25, 4\]"),
        (lambda: DisturbanceSpec(frequency_scale=0.0), r"DisturbanceSpec\.frequency_scale"),
        (lambda: Task(path=LiftParameters(((9, 5, 4), (10, 5, 5)), 0.0, 5.0), duration=4.0), r"move_end"),
        (lambda: Task.from_dict({"duraton": 4.0}), r"unknown task keys \['duraton'\]"),
    ],
)
def test_bad_values_raise_naming_the_parameter(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_physical_bounds_contain_the_default_ranges():
    d = TaskDistribution()
    for name, (lo, hi, _) in PHYSICAL_BOUNDS.items():
        if name != "rope_stiffness":
            assert lo <= getattr(d, name)[0] <= getattr(d, name)[1] <= hi


# =========================================================================== path files
def _write(tmp_path, data, name="path.json"):
    f = tmp_path / name
    f.write_text(json.dumps(data) if name.endswith(".json") else data)
    return f


def test_path_file_gives_the_waypoint_spline(tmp_path):
    data = {"times": [0, 2, 4], "points": [[10, 5.8, 5], [11, 5.8, 7], [11, 6.5, 9]]}
    path = load_path_file(_write(tmp_path, data))
    assert isinstance(path, WaypointPath)
    np.testing.assert_allclose(path.position(np.array([0.0, 2.0])), [[10, 5.8, 5], [11, 5.8, 7]], atol=1e-12)
    np.testing.assert_allclose(path.velocity(np.array([0.0, 4.0])), 0.0, atol=1e-12)  # clamped: at rest


@pytest.mark.parametrize(
    "data, match",
    [
        ({"times": [0, 2, 4], "points": [[10, 5.8, 5], [11, 5.8], [11, 6.5, 9]]}, r"point 1 \(t = 2 s\).*3 coordinates"),
        ({"times": [0, 2, 4], "points": [[10, 5.8, 5], [11, 5.8, 7]]}, r"one point per time"),
        ({"times": [0, 2, 4], "points": [[10, 5.8, 5], [11, 5.8, 7], [11, float("nan"), 9]]},
         r"point 2 \(t = 4 s\) is not finite"),
        ({"times": [0, 2, 2], "points": [[10, 5.8, 5], [11, 5.8, 7], [11, 6.5, 9]]},
         r"point 2 \(t = 2 s\) is not after point 1 \(t = 2 s\)"),
        ({"times": [0, 2, 4], "points": [[10, 5.8, 5], [30, 5.8, 7], [11, 6.5, 9]]},
         r"point 1 \(t = 2 s, P = \[30.0, 5.8, 7.0\] m\) is outside the workspace"),
        ({"times": [0, 2, 4], "points": [[10, 5.8, 5], [11, 5.8, 7], [11, 6.5, -1]]},
         r"point 2 \(t = 4 s.*not above the ground"),
        ({"times": [1, 2, 4], "points": [[10, 5.8, 5], [11, 5.8, 7], [11, 6.5, 9]]}, r"point 0 is at t = 1 s"),
        ({"time": [0, 2]}, r"keys 'times'"),
    ],
)
def test_bad_path_files_name_the_point_and_its_time(tmp_path, data, match):
    with pytest.raises(ValueError, match=match):
        load_path_file(_write(tmp_path, data))


def test_path_file_spline_that_leaves_the_workspace_names_the_segment(tmp_path):
    # valid points within 4.5 m of the centroid, but a sharp stop makes the clamped spline overshoot far beyond
    data = {"times": [0, 0.2, 2], "points": [[10, 5.8, 5], [14.5, 5.8, 5], [14.5, 5.8, 5]]}
    try:
        load_path_file(_write(tmp_path, data))
    except ValueError as exc:
        assert "spline between point 1 (t = 0.2 s) and point 2 (t = 2 s) leaves the workspace at t = 0.25 s" in str(exc)
    else:
        pytest.fail("expected a ValueError")


def test_yaml_path_file(tmp_path):
    pytest.importorskip("yaml")
    text = "times: [0, 2, 4]\npoints:\n  - [10, 5.8, 5]\n  - [11, 5.8, 7]\n  - [11, 6.5, 9]\n"
    assert isinstance(load_path_file(_write(tmp_path, text, "path.yaml")), WaypointPath)


def test_import_cpmmc_gym_does_not_import_the_tasks():
    code = "import sys, cpmmc_gym; assert 'cpmmc_gym.tasks' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])
