"""Model error (issue 9): the plant integrates its true parameters, controllers get only the nominal model."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cpmmc_gym  # noqa: F401
from cpmmc_gym import CPMMCParams
from cpmmc_gym.controllers import PDController, make_controller
from cpmmc_gym.runner import run_trial, run_trials

KW = dict(terminate_on_slack=False, disturbance="none")


def test_without_nominal_params_the_model_is_the_plant():
    env = gym.make("CPMMC-v0", payload_mass=3900.0)
    u = env.unwrapped
    assert u.model.params == u.true_params and u.model.payload_mass == 3900.0


def test_the_plant_integrates_the_true_load_and_controllers_see_the_nominal_one():
    nominal = CPMMCParams(payload_mass=3000.0)
    env = gym.make("CPMMC-v0", params=CPMMCParams(payload_mass=3900.0), nominal_params=nominal, **KW)
    u = env.unwrapped
    assert u.model.payload_mass == 3000.0 and u.true_params.payload_mass == 3900.0
    _, info = env.reset(seed=0)
    assert info["payload_mass"] == 3000.0  # what controllers are told
    # the same PD, with fixed gains and a constant bias (so it reads nothing of the load), on the mismatched
    # env and on a plain 3.9 t env: the plant is the 3.9 t plant, so the trajectories are identical
    kp, kd = PDController.from_env(env, gain_payload_mass=3000.0).kp, PDController.from_env(env).kd
    exact = gym.make("CPMMC-v0", payload_mass=3900.0, **KW)
    runs = []
    for e in (env, exact):
        runs.append(run_trial(e, PDController(e.unwrapped.model, kp, kd, e.unwrapped.observation_structure, "none"),
                              seed=0))
    mismatched, same_plant = runs
    np.testing.assert_array_equal(mismatched.log["q"], same_plant.log["q"])
    assert mismatched.log["payload_mass"] == 3000.0


def test_computed_torque_degrades_under_model_error_and_the_ilc_still_learns():
    """The reason the benchmark needs model error: exact computed torque is nearly perfect, a 30 % load error is not."""
    exact = gym.make("CPMMC-v0", payload_mass=3900.0, **KW)
    ct_exact = run_trial(exact, make_controller("ct", exact), seed=0).metrics["max_load_error"]
    wrong = gym.make("CPMMC-v0", params=CPMMCParams(payload_mass=3900.0), nominal_params=CPMMCParams(), **KW)
    ct_wrong = run_trial(wrong, make_controller("ct", wrong), seed=0).metrics["max_load_error"]
    assert ct_exact < 0.01 and ct_wrong > 10 * ct_exact
    ilc = run_trials(wrong, make_controller("ilc", wrong), 4, seed=0)
    errors = [r.metrics["max_load_error"] for r in ilc]
    assert errors[-1] < 0.5 * errors[0]  # learning from trial to trial compensates what the model gets wrong


def test_vector_env_reports_nominal_loads_and_matches_single_envs():
    true, nominal = CPMMCParams(payload_mass=3900.0), CPMMCParams(payload_mass=3000.0)
    venv = gym.make_vec("CPMMC-v0", num_envs=2, vectorization_mode="vector_entry_point", params=true,
                        nominal_params=nominal, payload_masses=[3900.0, 7800.0], duration=0.5, **KW)
    _, info = venv.reset(seed=0)
    np.testing.assert_allclose(info["payload_mass"], [3000.0, 6000.0])
    assert venv.unwrapped.model.payload_mass == 3000.0
    results = run_trials(venv, make_controller("pd", venv), 1, seed=0)
    env = gym.make("CPMMC-v0", params=true, nominal_params=nominal, duration=0.5, **KW)
    single = run_trial(env, make_controller("pd", env), seed=0)
    np.testing.assert_allclose(results[0][0].log["q"], single.log["q"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("field, value", [("boom_length", 21.0), ("luffing", "actuated"), ("crane_spacing", 19.0)])
def test_nominal_params_may_not_change_the_geometry(field, value):
    with pytest.raises(ValueError, match=f"nominal_params.{field}"):
        gym.make("CPMMC-v0", nominal_params=CPMMCParams(**{field: value}))


def test_nominal_params_must_be_params():
    with pytest.raises(ValueError, match="nominal_params must be a CPMMCParams"):
        gym.make("CPMMC-v0", nominal_params={"payload_mass": 3000.0})
