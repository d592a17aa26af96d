"""Policy input features (docs/model.md s. 12.6): what they are, and that training and deployment feed one input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium import spaces

pytest.importorskip("stable_baselines3")

from cpmmc_gym.controllers import PolicyFeatures, env_info, make_controller  # noqa: E402
from cpmmc_gym.controllers.policy import build_residual_controller  # noqa: E402
from cpmmc_gym.controllers.residual import ResidualRule  # noqa: E402
from cpmmc_gym.envs import CPMMCEnv, CPMMCVectorEnv  # noqa: E402
from cpmmc_gym.tasks import TaskSuite, load_suite  # noqa: E402
from cpmmc_gym.wrappers import ObservationScaler  # noqa: E402
from training.train_residual import main, parse_args  # noqa: E402
from training.vec_env import ResidualVecEnv  # noqa: E402

PREVIEW = (0, 10, 25)


class RecordingPolicy:
    """A stand-in for an SB3 model: a fixed action, and every input it was given."""

    def __init__(self, n_obs: int, dof: int, action: float = 0.0):
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,))
        self.action = action
        self.dof = dof
        self.inputs: list[np.ndarray] = []

    def predict(self, x, deterministic=True):
        x = np.asarray(x, dtype=np.float64)
        self.inputs.append(x.copy())
        return np.full(x.shape[:-1] + (self.dof,), self.action), None


def _begin_all(controllers, info, n):
    for c in controllers:
        for i in range(n):
            c.begin_trial(int(info["trial"][i]), env_info(info, i), i)


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_the_feedforward_feature_in_residual_units_is_what_computed_torque_adds_to_pd(luffing):
    """f * scale = tau_CT - tau_PD on every step of a vector env of validation tasks (model error on) and of a
    single env: the action a = f over PD is computed torque."""
    tasks = TaskSuite("three", load_suite("validation").tasks[:3])
    env = CPMMCVectorEnv(num_envs=3, task=tasks, reference_preview=PREVIEW, luffing=luffing,
                         terminate_on_slack=False)
    pd, ct = make_controller("pd", env), make_controller("ct", env)
    rule = ResidualRule(pd, "plant", model=env.model)
    feats = PolicyFeatures(["feedforward"], env.model)
    idx = np.arange(3)
    obs, info = env.reset(seed=0)
    _begin_all((rule, ct), info, 3)
    largest = 0.0
    for _ in range(60):
        f = feats(info, idx, rule.scales(idx))
        assert f.shape == (3, env.dof)
        want = ct.act_batch(obs, info, idx) - pd.act_batch(obs, info, idx)
        np.testing.assert_allclose(f * rule.scales(idx), want, rtol=1e-10, atol=1e-9 * np.abs(want).max())
        largest = max(largest, np.abs(f).max())
        obs, _, _, _, info = env.step(pd.act_batch(obs, info, idx))
    assert largest > 1e-2  # the paths accelerate: the feature is not trivially zero
    single = CPMMCEnv(task=tasks.tasks[1], reference_preview=PREVIEW, luffing=luffing)
    pd1, ct1 = make_controller("pd", single), make_controller("ct", single)
    rule1 = ResidualRule(pd1, "plant", model=single.model)
    obs, info = single.reset(seed=0)
    rule1.begin_trial(0, info, 0)
    ct1.begin_trial(0, info, 0)
    feats1 = PolicyFeatures(["feedforward"], single.model)
    for _ in range(40):
        f1 = feats1(info, 0, rule1.scales([0])[0])
        assert f1.shape == (single.model.dof,)
        want = ct1.act(obs, info, 0) - pd1.act(obs, info, 0)
        np.testing.assert_allclose(f1 * rule1.scales([0])[0], want, rtol=1e-10, atol=1e-9 * max(np.abs(want).max(), 1))
        obs, *_, info = single.step(pd1.act(obs, info, 0))


def test_training_env_and_deployed_controller_give_the_policy_one_input():
    """ResidualVecEnv's agent observation (features on) equals what the deployed ResidualController hands its
    policy, step by step, on the same tasks with the same actions, through episode ends: the terminal
    observation and the first one of the next trial included."""
    tasks = TaskSuite("two", load_suite("validation").tasks[:2])
    kw = dict(task=tasks, reference_preview=PREVIEW, terminate_on_slack=False, max_episode_steps=40)
    venv = ResidualVecEnv(2, base="pd", seed=0, policy_features=("feedforward",), **kw)
    env = CPMMCVectorEnv(num_envs=2, **kw)
    policy = RecordingPolicy(venv.observation_space.shape[0], env.dof, action=0.05)
    config = {"algorithm": "ppo", "base": "pd", "scale": "plant", "obs_scaler": venv.obs_scaler.to_dict(),
              "policy_features": ["feedforward"]}
    ctrl = build_residual_controller(policy, config, env)
    assert ctrl.features is not None
    assert venv.observation_space.shape[0] == venv.obs_scaler.offset.size + env.dof
    train_obs = venv.reset()
    obs, info = env.reset(seed=0)
    _begin_all((ctrl,), info, 2)
    ends = 0
    for _ in range(100):
        tau = ctrl.act_batch(obs, info)
        np.testing.assert_allclose(policy.inputs[-1], train_obs, rtol=1e-6, atol=1e-6)
        venv.step_async(np.full((2, env.dof), 0.05))
        train_obs, _, done, infos = venv.step_wait()
        obs, _, term, trunc, info = env.step(tau)
        assert np.array_equal(done, term | trunc)
        if done.any():
            ends += 1
            ctrl.act_batch(obs, info)  # what the controller would see at the terminal observation
            for i in np.flatnonzero(done):
                np.testing.assert_allclose(policy.inputs[-1][i], infos[i]["terminal_observation"], rtol=1e-6,
                                           atol=1e-6)
            obs, _, _, _, info = env.step(np.zeros((2, env.dof)))  # next-step autoreset: the action is ignored
            _begin_all((ctrl,), info, 2)
    assert ends == 2


def test_policy_features_reject_bad_input_naming_the_parameter(capsys):
    model = CPMMCEnv().model
    for bad in (["nope"], [], ["feedforward", "feedforward"]):
        with pytest.raises(ValueError, match="policy_features"):
            PolicyFeatures(bad, model)
    with pytest.raises(SystemExit) as exc:
        parse_args(["--policy-features", "nope"])
    assert exc.value.code == 2 and "--policy-features" in capsys.readouterr().err
    with pytest.raises(ValueError, match="obs_scaler"):
        ResidualVecEnv(1, base="pd", obs_scaler=None, policy_features=("feedforward",))


def test_a_policy_trained_with_features_records_them_and_loads_only_with_them(tmp_path):
    out = tmp_path / "run"
    main(["--algo", "ppo", "--base", "pd", "--tasks", "train", "--policy-features", "feedforward",
          "--n-envs", "2", "--total-steps", "400", "--n-steps", "200", "--batch-size", "200", "--n-epochs", "1",
          "--eval-freq", "400", "--checkpoint-freq", "400", "--select-on", "paper", "--out", str(out),
          "--no-tensorboard", "--no-progress", "--verbose", "0"])
    cfg = json.loads((out / "final" / "policy.json").read_text())
    assert cfg["policy_features"] == ["feedforward"]
    from training import load_controller

    env = CPMMCEnv(task=load_suite("validation").tasks[0], reference_preview=PREVIEW)
    ctrl = load_controller(out / "final", env)
    obs, info = env.reset(seed=0)
    ctrl.begin_trial(0, info, 0)
    assert np.isfinite(ctrl.act(obs, info, 0)).all()
    # without the features the observation sizes disagree, and the error says so
    cfg.pop("policy_features")
    from cpmmc_gym.controllers.policy import load_policy

    model, _ = load_policy(out / "final")
    with pytest.raises(ValueError, match="features"):
        build_residual_controller(model, cfg, env)
    assert isinstance(ObservationScaler.from_dict(cfg["obs_scaler"]), ObservationScaler)
