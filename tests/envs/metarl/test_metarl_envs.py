"""The task-conditioned Meta-RL envs (`pdts.envs.metarl`): conformance, tasks, batched sampler."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")
torch = pytest.importorskip("torch")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import pdts.envs.metarl as metarl  # noqa: E402
from pdts.errors import InputDataError  # noqa: E402
from pdts.metarl.policy import init_policy  # noqa: E402
from pdts.metarl.rollout import BatchedSampler  # noqa: E402

# id -> (obs dim, action dim, horizon, a task, another task)
EXPECTED = {
    "pdts/HalfCheetahVel-v0": (17, 6, 200, [0.5], [1.8]),
    "pdts/HalfCheetahMassVel-v0": (17, 6, 200, [0.8, 0.5], [1.2, 1.8]),
    "pdts/Walker2dVel-v0": (17, 6, 200, [0.5], [1.8]),
    "pdts/Walker2dMassVel-v0": (17, 6, 200, [0.8, 0.5], [1.2, 1.8]),
    "pdts/ReacherPos-v0": (10, 2, 50, [0.1, -0.05], [-0.2, 0.2]),
}


def rollout(env, task, actions, seed=3):
    obs, info = env.reset(seed=seed, options={"task": task})
    observations, rewards, task_rewards = [obs], [], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        task_rewards.append(info["task_reward"])
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), np.array(task_rewards)


def actions_for(env, n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, env.action_space.shape[0]))


def test_every_id_is_registered_with_its_horizon():
    assert set(metarl.ENV_IDS) == set(EXPECTED)
    for env_id, (obs_dim, act_dim, horizon, *_rest) in EXPECTED.items():
        env = gym.make(env_id)
        assert env.spec.max_episode_steps == horizon
        assert env.observation_space.shape == (obs_dim,)
        assert env.action_space.shape == (act_dim,)
        env.close()


def test_registered_horizons_are_the_families_horizons():
    # pdts.envs registers these ids without importing MuJoCo, so it writes the horizons itself
    for env_id, family in metarl.FAMILIES.items():
        assert gym.registry[env_id].max_episode_steps == family.HORIZON, env_id


@pytest.mark.parametrize("module", ["pdts.envs", "pdts.envs.metarl"])
def test_make_without_import_through_the_module_prefix(module):
    env = gym.make(f"{module}:pdts/ReacherPos-v0")
    assert env.unwrapped.task_space.names == ("goal_x", "goal_y")


def test_importing_pdts_envs_registers_the_metarl_ids_without_mujoco():
    code = (
        "import sys, gymnasium, pdts.envs\n"
        f"assert all(i in gymnasium.registry for i in {list(EXPECTED)!r}), 'not registered'\n"
        "assert 'mujoco' not in sys.modules, 'eager import'\n"
        "env = gymnasium.make('pdts/ReacherPos-v0')\n"
        "assert env.spec.max_episode_steps == 50\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("env_id", sorted(EXPECTED))
def test_gymnasium_check_env_passes(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded observation boxes, as every MuJoCo env
        check_env(gym.make(env_id).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", sorted(EXPECTED))
def test_sb3_check_env_passes(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sb3_checker.check_env(gym.make(env_id), warn=False, skip_render_check=True)


@pytest.mark.parametrize("env_id", sorted(EXPECTED))
def test_the_task_is_reported_and_sticky(env_id):
    *_, task, _other = EXPECTED[env_id]
    env = gym.make(env_id)
    _, info = env.reset(seed=0, options={"task": task})
    np.testing.assert_allclose(info["task"], task)
    env.reset(seed=1)
    np.testing.assert_allclose(env.unwrapped.task, task)
    with pytest.raises(InputDataError, match="task"):
        env.reset(options={"task": [5.0] * len(task)})


@pytest.mark.parametrize("env_id", ["pdts/HalfCheetahVel-v0", "pdts/Walker2dVel-v0"])
def test_target_velocity_changes_the_reward_not_the_dynamics(env_id):
    *_, task, other = EXPECTED[env_id]
    env = gym.make(env_id)
    actions = actions_for(env, 30)
    obs_a, rew_a, tr_a = rollout(env, task, actions)
    obs_b, rew_b, tr_b = rollout(env, other, actions)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.allclose(rew_a, rew_b)
    # the task enters through -|v - v*| only: the rest of the reward is the same
    np.testing.assert_allclose(rew_a - tr_a, rew_b - tr_b, atol=1e-12)
    dt = env.unwrapped.dt
    velocity = np.diff(_x_positions(env, task, actions)) / dt
    np.testing.assert_allclose(tr_a, -np.abs(velocity - task[-1]), atol=1e-9)


def _x_positions(env, task, actions, seed=3):
    env.reset(seed=seed, options={"task": task})
    xs = [env.unwrapped.data.qpos[0]]
    for action in actions:
        env.step(action)
        xs.append(env.unwrapped.data.qpos[0])
    return np.array(xs)


@pytest.mark.parametrize("env_id", ["pdts/HalfCheetahMassVel-v0", "pdts/Walker2dMassVel-v0"])
def test_mass_scale_changes_the_dynamics_and_is_idempotent(env_id):
    env = gym.make(env_id)
    base = env.unwrapped.family.base_mass
    actions = actions_for(env, 20)
    obs_light, *_ = rollout(env, [0.8, 1.0], actions)
    np.testing.assert_allclose(env.unwrapped.model.body_mass, 0.8 * base)
    obs_heavy, *_ = rollout(env, [1.2, 1.0], actions)
    np.testing.assert_allclose(env.unwrapped.model.body_mass, 1.2 * base)
    assert not np.allclose(obs_light[1:], obs_heavy[1:])
    obs_again, *_ = rollout(env, [0.8, 1.0], actions)
    np.testing.assert_array_equal(obs_light, obs_again)


def test_reacher_goal_changes_the_reward_as_the_pre_step_distance():
    env = gym.make("pdts/ReacherPos-v0")
    actions = actions_for(env, 10)
    for goal in ([0.1, -0.05], [-0.2, 0.2]):
        env.reset(seed=3, options={"task": goal})
        data = env.unwrapped.data
        np.testing.assert_allclose(data.qpos[-2:], goal)
        tip = data.xpos[env.unwrapped.family._tip, :2].copy()
        _, reward, terminated, _, info = env.step(actions[0])
        distance = np.linalg.norm(tip - np.asarray(goal))
        assert info["task_reward"] == pytest.approx(-distance)
        assert reward == pytest.approx(-distance - actions[0] @ actions[0])
        assert not terminated
    _, rew_a, _ = rollout(env, [0.1, -0.05], actions)
    _, rew_b, _ = rollout(env, [-0.2, 0.2], actions)
    assert not np.allclose(rew_a, rew_b)


def test_reacher_terminates_when_the_target_drifts():
    env = gym.make("pdts/ReacherPos-v0")
    env.reset(seed=0, options={"task": [0.1, 0.1]})
    assert not env.step(np.zeros(2))[2]
    env.unwrapped.data.qpos[-2] += 0.01
    assert env.step(np.zeros(2))[2]


def test_actions_are_clipped_before_physics_and_control_cost():
    env = gym.make("pdts/HalfCheetahVel-v0")
    big = np.full(6, 3.0)
    obs_big, rew_big, tr_big = rollout(env, [1.0], [big])
    obs_one, rew_one, tr_one = rollout(env, [1.0], [np.ones(6)])
    np.testing.assert_array_equal(obs_big, obs_one)
    assert rew_big[0] == pytest.approx(tr_big[0] - 0.05 * 6)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(3))


@pytest.mark.parametrize("env_id", sorted(EXPECTED))
def test_batched_sampler_matches_the_gymnasium_env(env_id):
    """One task, one trajectory: same reset stream, same actions -> same observations and
    rewards as stepping the registered env."""
    family = metarl.FAMILIES[env_id]()
    *_, task, _other = EXPECTED[env_id]
    sampler = BatchedSampler(family, horizon=15)
    params = init_policy(family.OBS_DIM, family.act_dim, (8,),
                         generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    episodes = sampler.sample(np.array([task]), params, 1, rng=np.random.default_rng(11),
                              generator=torch.Generator().manual_seed(1), batched_params=False)
    env = gym.make(env_id)
    actions = episodes.actions[0, :, 0].numpy()
    obs, rewards, task_rewards = rollout(env, task, actions, seed=11)
    np.testing.assert_allclose(episodes.obs[0, :, 0].numpy(), obs[:-1], atol=1e-12)
    np.testing.assert_allclose(episodes.rewards[0, :, 0].numpy(), rewards, atol=1e-12)
    np.testing.assert_allclose(episodes.task_rewards[0, :, 0].numpy(), task_rewards,
                               atol=1e-12)
    assert sampler.env_steps == 15


@pytest.mark.parametrize("env_id", ["pdts/ReacherPos-v0", "pdts/HalfCheetahMassVel-v0"])
def test_batched_sampler_is_bit_identical_to_a_loop_over_mjdata(env_id):
    """The sampler steps all trajectories in one `mujoco.batch` call; replaying its actions on
    one `MjData` per trajectory (reset, `step`, `read` of the family) must give the very same
    numbers, for several tasks and trajectories and per-task models."""
    import mujoco

    family = metarl.FAMILIES[env_id]()
    k, n, horizon = 3, 2, 12
    tasks = family.task_space.sample(k, np.random.default_rng(4))
    params = init_policy(family.OBS_DIM, family.act_dim, (8,),
                         generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    sampler = BatchedSampler(family, horizon=horizon)
    for _ in range(2):  # the second call reuses the batch
        episodes = sampler.sample(tasks, params, n, rng=np.random.default_rng(5),
                                  generator=torch.Generator().manual_seed(6),
                                  batched_params=False)
    rng = np.random.default_rng(5)
    models, datas = [], []
    for i in range(k * n):
        model = family.new_model()
        family.apply_task(model, tasks[i // n])
        data = mujoco.MjData(model)
        family.reset(model, data, tasks[i // n], rng)
        models.append(model)
        datas.append(data)
    state = np.zeros((k * n, family.state_dim))
    for i in range(k * n):
        family.read(datas[i], state[i])
    slot_task = np.repeat(tasks, n, axis=0)
    actions = episodes.actions.numpy()  # (K, T, N, a)
    for t in range(horizon):
        obs = family.observe(state, slot_task)
        np.testing.assert_array_equal(episodes.obs[:, t].numpy().reshape(k * n, -1), obs)
        act = np.clip(actions[:, t].reshape(k * n, -1), -1.0, 1.0)
        after = np.zeros_like(state)
        for i in range(k * n):
            family.step(models[i], datas[i], act[i])
            family.read(datas[i], after[i])
        reward, task_reward, _ = family.reward(state, after, act, slot_task)
        np.testing.assert_array_equal(episodes.rewards[:, t].numpy().reshape(-1), reward)
        np.testing.assert_array_equal(episodes.task_rewards[:, t].numpy().reshape(-1),
                                      task_reward)
        state = after


def test_batched_sampler_gives_each_task_its_own_model():
    family = metarl.FAMILIES["pdts/HalfCheetahMassVel-v0"]()
    sampler = BatchedSampler(family, horizon=5)
    params = init_policy(17, 6, (8,), generator=torch.Generator().manual_seed(0))
    tasks = np.array([[0.75, 1.0], [1.25, 1.0]])
    episodes = sampler.sample(tasks, params, 3, rng=np.random.default_rng(0),
                              generator=torch.Generator().manual_seed(0), batched_params=False)
    assert episodes.shape == (2, 5, 3)
    np.testing.assert_allclose(sampler._models[0].body_mass, 0.75 * family.base_mass)
    np.testing.assert_allclose(sampler._models[1].body_mass, 1.25 * family.base_mass)
    with pytest.raises(InputDataError, match="tasks"):
        sampler.sample(np.array([[2.0, 1.0]]), params, 1, rng=np.random.default_rng(0),
                       generator=torch.Generator(), batched_params=False)
    with pytest.raises(InputDataError, match="n_traj"):
        sampler.sample(tasks, params, 0, rng=np.random.default_rng(0),
                       generator=torch.Generator(), batched_params=False)


def test_models_load_without_the_deprecation_log_and_match_the_compiler(tmp_path, monkeypatch):
    """half_cheetah.xml's `settotalmass` is applied after compiling: same masses and inertias
    as MuJoCo's compiler gives, and no MUJOCO_LOG.TXT in the working directory."""
    import os

    import mujoco

    from pdts.envs.metarl._family import GYM_ASSETS

    monkeypatch.chdir(tmp_path)
    family = metarl.FAMILIES["pdts/HalfCheetahVel-v0"]()
    gym.make("pdts/HalfCheetahVel-v0").reset(seed=0)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    reference = mujoco.MjModel.from_xml_path(os.path.join(GYM_ASSETS, "half_cheetah.xml"))
    np.testing.assert_array_equal(family.model.body_mass, reference.body_mass)
    np.testing.assert_array_equal(family.model.body_inertia, reference.body_inertia)
    assert float(family.model.body_mass.sum()) == pytest.approx(14.0)
