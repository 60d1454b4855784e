"""Tests of the task-conditioned domain-randomisation envs (`pdts.envs`)."""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")
pytest.importorskip("mujoco")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from pdts.envs import (  # noqa: E402
    ENV_IDS,
    ErgoReacherDR,
    LunarLanderDR,
    PusherDR,
    register_envs,
)
from pdts.errors import InputDataError  # noqa: E402
from pdts.spaces import Box  # noqa: E402

# id -> (obs dim, action dim, horizon, default task, a second task inside the space)
EXPECTED = {
    "pdts/LunarLanderDR-v0": (8, 2, 1000, [13.0], [5.0]),
    "pdts/LunarLanderDR-authors-v0": (8, 2, 1000, [13.0], [5.0]),
    "pdts/LunarLanderDR-landable-v0": (8, 2, 1000, [13.0], [10.0]),
    "pdts/PusherDR-v0": (12, 3, 100, [0.01, 0.025], [0.005, 0.012]),
    "pdts/PusherDR-near-v0": (12, 3, 100, [0.01, 0.025], [0.005, 0.012]),
    "pdts/PusherDR-vel-v0": (14, 3, 100, [0.01, 0.025], [0.005, 0.012]),
    "pdts/ErgoReacherDR-v0": (
        10, 4, 100, [1.0] * 4 + [18.0] * 4, [0.3, 1.5, 0.2, 2.0, 3, 9, 15, 20]
    ),
}


def make(env_id: str, **kwargs):
    return gym.make(env_id, **kwargs)


def rollout(env, actions, seed=0, task=None):
    """Observations (incl. the reset one), rewards and infos of a fixed action sequence."""
    options = None if task is None else {"task": task}
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards, infos = [obs], [], [info]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


def random_actions(env, n, seed=0):
    space = copy.deepcopy(env.action_space)
    space.seed(seed)
    return [space.sample() for _ in range(n)]


# ---------------------------------------------------------------------------------------------
# registration and gymnasium conformance
# ---------------------------------------------------------------------------------------------
def test_register_envs_is_idempotent_and_registers_all_ids():
    for env_id in ENV_IDS:  # importing pdts.envs registered them
        assert env_id in gym.registry
    specs = {env_id: gym.registry[env_id] for env_id in ENV_IDS}
    register_envs()
    register_envs()
    assert {env_id: gym.registry[env_id] for env_id in ENV_IDS} == specs
    assert gym.registry["pdts/LunarLanderDR-authors-v0"].kwargs == {"side_engine_power": 6.0}
    assert gym.registry["pdts/LunarLanderDR-landable-v0"].kwargs == {"task_low": 8.0}
    assert gym.registry["pdts/PusherDR-near-v0"].kwargs == {"reward_near_weight": 0.5}
    assert gym.registry["pdts/PusherDR-vel-v0"].kwargs == {"observe_puck_velocity": True}


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)


def test_importing_pdts_envs_registers_the_ids_and_imports_no_simulator():
    result = _python(
        "import sys, gymnasium, pdts.envs\n"
        f"assert all(i in gymnasium.registry for i in {list(ENV_IDS)!r}), 'not registered'\n"
        "assert 'mujoco' not in sys.modules and 'Box2D' not in sys.modules, 'eager import'\n"
        "assert 'pdts.envs.pusher' not in sys.modules, 'eager import'\n"
    )
    assert result.returncode == 0, result.stderr


def test_gymnasium_module_prefix_makes_an_env_without_any_import():
    result = _python(
        "import gymnasium as gym\n"
        "env = gym.make('pdts.envs:pdts/PusherDR-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "assert obs.shape == (12,) and info['task'].tolist() == [0.01, 0.025]\n"
    )
    assert result.returncode == 0, result.stderr


def test_without_gymnasium_the_package_imports_and_register_envs_says_what_to_install():
    result = _python(
        "import sys\n"
        "sys.modules['gymnasium'] = None  # as if it were not installed\n"
        "import pdts.envs\n"
        "from pdts.errors import MissingDependencyError\n"
        "try:\n"
        "    pdts.envs.register_envs()\n"
        "except MissingDependencyError as exc:\n"
        "    assert 'pdts[gym]' in str(exc), exc\n"
        "else:\n"
        "    raise SystemExit('no error')\n"
    )
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes(env_id):
    env = make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the +-inf MuJoCo observation bounds warn
        # the render check would open a window ("human"); this machine has no display
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env_passes(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded float64 observations are only advice
        sb3_checker.check_env(env, warn=False, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_horizon_and_task_space(env_id):
    obs_dim, act_dim, horizon, default, _ = EXPECTED[env_id]
    env = make(env_id)
    assert env.observation_space.shape == (obs_dim,)
    assert env.action_space.shape == (act_dim,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.spec.max_episode_steps == horizon
    base = env.unwrapped
    assert isinstance(base.task_space, Box)
    assert isinstance(type(base).task_space, Box)  # also usable without an instance
    assert base.task_space.dim == len(default)
    np.testing.assert_array_equal(base.default_task, default)
    np.testing.assert_array_equal(base.task, default)
    obs, info = env.reset(seed=0)
    assert obs.shape == (obs_dim,)
    np.testing.assert_array_equal(info["task"], default)
    # an episode is truncated exactly at the horizon (none of the envs terminates early under a
    # do-nothing policy within Pusher/Ergo; Lunar may land or crash earlier)
    if horizon == 100:
        for t in range(horizon):
            *_, terminated, truncated, _ = env.step(np.zeros(act_dim, dtype=np.float32))
            assert not terminated
            assert truncated == (t == horizon - 1)


def test_task_space_bounds():
    np.testing.assert_array_equal(LunarLanderDR.task_space.low, [4.0])
    np.testing.assert_array_equal(LunarLanderDR.task_space.high, [20.0])
    np.testing.assert_array_equal(PusherDR.task_space.low, [0.004, 0.01])
    np.testing.assert_array_equal(PusherDR.task_space.high, [0.01, 0.025])
    np.testing.assert_array_equal(ErgoReacherDR.task_space.low, [0.1] * 4 + [2.0] * 4)
    np.testing.assert_array_equal(ErgoReacherDR.task_space.high, [2.0] * 4 + [20.0] * 4)


def test_render_mode_none_and_rgb_array_renders_or_fails_clearly():
    env = make("pdts/PusherDR-v0")
    env.reset(seed=0)
    assert env.unwrapped.render_mode is None
    # in a subprocess: a broken OpenGL setup must not take the test session down
    code = (
        "import gymnasium, numpy, pdts.envs\n"
        "env = gymnasium.make('pdts/ErgoReacherDR-v0', render_mode='rgb_array',\n"
        "                     width=64, height=64)\n"
        "env.reset(seed=0)\n"
        "try:\n"
        "    frame = env.render()\n"
        "    assert frame.shape == (64, 64, 3), frame.shape\n"
        "    print('rendered')\n"
        "except RuntimeError as exc:\n"
        "    assert 'OpenGL' in str(exc), exc\n"
        "    print('clear error')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() in ("rendered", "clear error")


# ---------------------------------------------------------------------------------------------
# the task contract
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_set_task_takes_effect_only_at_reset(env_id):
    _, _, _, default, other = EXPECTED[env_id]
    env = make(env_id)
    actions = random_actions(env, 20, seed=3)
    ref_obs, _, ref_infos = rollout(env, actions, seed=7)

    env.reset(seed=7)
    observations = []
    for t, action in enumerate(actions):
        if t == 5:
            env.unwrapped.set_task(other)  # mid-episode: pending only
            np.testing.assert_array_equal(env.unwrapped.task, default)
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        np.testing.assert_array_equal(info["task"], default)
        if terminated or truncated:
            break
    # the pending task did not change the running episode's dynamics
    np.testing.assert_array_equal(np.array(observations), ref_obs[1 : len(observations) + 1])

    _, info = env.reset(seed=7)
    np.testing.assert_array_equal(info["task"], other)
    np.testing.assert_array_equal(env.unwrapped.task, other)
    info = env.step(actions[0])[-1]
    np.testing.assert_array_equal(info["task"], other)
    # the task is sticky: a reset without a new task keeps it
    _, info = env.reset(seed=8)
    np.testing.assert_array_equal(info["task"], other)
    assert ref_infos[0]["task"].dtype == np.float64


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_options_task_and_priority_over_pending(env_id):
    _, _, _, default, other = EXPECTED[env_id]
    env = make(env_id)
    _, info = env.reset(seed=0, options={"task": other})
    np.testing.assert_array_equal(info["task"], other)
    np.testing.assert_array_equal(env.unwrapped.task, other)

    env.unwrapped.set_task(default)
    _, info = env.reset(seed=0, options={"task": other})  # options win over pending set_task
    np.testing.assert_array_equal(info["task"], other)
    _, info = env.reset(seed=0)  # ... and the pending task was dropped
    np.testing.assert_array_equal(info["task"], other)

    # info["task"] is a copy
    info["task"][0] = -123.0
    _, _, _, _, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(info["task"], other)
    # list, array and (1, d) inputs are accepted
    env.unwrapped.set_task(np.asarray(default)[None, :])
    _, info = env.reset()
    np.testing.assert_array_equal(info["task"], default)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_invalid_tasks_raise_input_data_error(env_id):
    _, _, _, default, _ = EXPECTED[env_id]
    env = make(env_id)
    base = env.unwrapped
    outside = np.asarray(base.task_space.high) * 1.5
    with pytest.raises(InputDataError, match="task space"):
        base.set_task(outside)
    with pytest.raises(InputDataError, match="task space"):
        env.reset(options={"task": outside})
    with pytest.raises(InputDataError, match="shape"):
        base.set_task(list(default) + [1.0])
    with pytest.raises(InputDataError, match="one task"):
        base.set_task(np.stack([default, default]))
    with pytest.raises(InputDataError):
        base.set_task([np.nan] * len(default))
    # nothing was changed by the failed calls
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["task"], default)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_trajectory(env_id):
    _, _, _, _, other = EXPECTED[env_id]
    env_a, env_b = make(env_id), make(env_id)
    actions = random_actions(env_a, 60, seed=1)
    obs_a, rew_a, _ = rollout(env_a, actions, seed=11, task=other)
    obs_b, rew_b, _ = rollout(env_b, actions, seed=11, task=other)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    # ... and a different seed gives a different initial state
    obs_c, _, _ = rollout(env_b, actions[:1], seed=12, task=other)
    assert not np.array_equal(obs_a[0], obs_c[0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_keeps_task(env_id):
    _, _, _, _, other = EXPECTED[env_id]
    base = make(env_id).unwrapped
    base.reset(seed=0, options={"task": other})
    clone = pickle.loads(pickle.dumps(base))
    np.testing.assert_array_equal(clone.task, other)
    actions = random_actions(base, 10)
    np.testing.assert_array_equal(
        rollout(base, actions, seed=5)[0], rollout(clone, actions, seed=5)[0]
    )


# ---------------------------------------------------------------------------------------------
# LunarLander: main engine power
# ---------------------------------------------------------------------------------------------
def _lunar_vy_gain(env, power, steps=15):
    obs, _ = env.reset(seed=0, options={"task": [power]})
    vy0 = obs[3]
    for _ in range(steps):
        obs, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))  # full main engine
    return obs[3] - vy0


def test_lunar_main_engine_power_changes_dynamics():
    env = make("pdts/LunarLanderDR-v0")
    gains = [_lunar_vy_gain(env, p) for p in (4.0, 13.0, 20.0)]
    assert gains[0] < gains[1] < gains[2]
    assert gains[2] - gains[0] > 0.3  # normalised vy units; clearly more upward push
    # the power is a per-env setting: gymnasium's module constants are untouched
    from gymnasium.envs.box2d import lunar_lander as gym_lunar

    assert gym_lunar.MAIN_ENGINE_POWER == 13.0 and gym_lunar.SIDE_ENGINE_POWER == 0.6


def test_two_lunar_envs_interleaved_keep_their_own_power():
    actions = [np.array([1.0, 0.0], dtype=np.float32)] * 10 + [
        np.array([0.8, 0.9], dtype=np.float32)
    ] * 10
    solo = {
        p: rollout(make("pdts/LunarLanderDR-v0"), actions, seed=4, task=[p])[0]
        for p in (4.0, 20.0)
    }
    env_lo, env_hi = make("pdts/LunarLanderDR-v0"), make("pdts/LunarLanderDR-v0")
    obs_lo, _ = env_lo.reset(seed=4, options={"task": [4.0]})
    obs_hi, _ = env_hi.reset(seed=4, options={"task": [20.0]})
    lo, hi = [obs_lo], [obs_hi]
    for action in actions:
        lo.append(env_lo.step(action)[0])
        hi.append(env_hi.step(action)[0])
    lo, hi = np.array(lo), np.array(hi)
    assert not np.allclose(lo, hi)
    np.testing.assert_array_equal(lo, solo[4.0])
    np.testing.assert_array_equal(hi, solo[20.0])


def test_lunar_side_engine_preset_and_ood_range():
    side = [np.array([0.0, 1.0], dtype=np.float32)] * 10  # right side engine only
    gym_obs = rollout(make("pdts/LunarLanderDR-v0"), side, seed=2)[0]
    authors_obs = rollout(make("pdts/LunarLanderDR-authors-v0"), side, seed=2)[0]
    assert make("pdts/LunarLanderDR-authors-v0").unwrapped.side_engine_power == 6.0
    # a 10x stronger side engine spins the lander much faster
    assert abs(authors_obs[-1, 5]) > 3 * abs(gym_obs[-1, 5])

    ood = make("pdts/LunarLanderDR-v0", task_low=1.0, task_high=23.0)
    np.testing.assert_array_equal(ood.unwrapped.task_space.low, [1.0])
    for power in (1.0, 23.0):
        _, info = ood.reset(seed=0, options={"task": [power]})
        np.testing.assert_array_equal(info["task"], [power])
    with pytest.raises(InputDataError):
        make("pdts/LunarLanderDR-v0").reset(options={"task": [23.0]})
    with pytest.raises(InputDataError, match="default"):
        LunarLanderDR(task_low=1.0, task_high=4.0)


# ---------------------------------------------------------------------------------------------
# Pusher: puck frictionloss and damping
# ---------------------------------------------------------------------------------------------
# strike: all joints at full torque towards the puck region, then pull back so the puck slides off
SWEEP = (
    [np.full(3, -1.0, np.float32)] * 12 + [np.full(3, 1.0, np.float32)] * 10
    + [np.zeros(3, np.float32)] * 58
)


def _puck_travel(env, seed, task):
    """Path length of the puck under the fixed strike `SWEEP`."""
    env.reset(seed=seed, options={"task": task})
    base = env.unwrapped
    path, prev = 0.0, base.puck_xy
    for action in SWEEP:
        env.step(action)
        cur = base.puck_xy
        path += float(np.linalg.norm(cur - prev))
        prev = cur
    return path


@pytest.fixture(scope="module")
def pusher_hit_seed():
    env = make("pdts/PusherDR-v0")
    for seed in range(50):
        if _puck_travel(env, seed, [0.01, 0.025]) > 0.2:  # the strike sends this seed's puck off
            return seed
    pytest.fail("the strike never hit the puck")


def test_pusher_puck_starts_at_rest_and_in_range():
    env = make("pdts/PusherDR-v0")
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        puck, goal = obs[8:10], obs[10:12]
        assert np.all(puck >= [0.4, -1.0]) and np.all(puck <= [1.2, -0.5])
        assert np.all(goal >= [0.8, -1.2]) and np.all(goal <= [1.2, -0.8])
        assert np.linalg.norm(puck - goal) > 0.45
        np.testing.assert_array_equal(env.unwrapped.goal, goal)
        obs2, *_ = env.step(np.zeros(3, np.float32))
        np.testing.assert_allclose(obs2[8:10], puck, atol=1e-12)  # not in contact at reset


def test_pusher_frictionloss_changes_puck_motion(pusher_hit_seed):
    env = make("pdts/PusherDR-v0")
    low = _puck_travel(env, pusher_hit_seed, [0.004, 0.025])
    high = _puck_travel(env, pusher_hit_seed, [0.01, 0.025])
    assert low > 1.2 * high > 0.2
    assert env.unwrapped.model.dof_frictionloss[-2:].tolist() == [0.01, 0.01]


def test_pusher_damping_changes_puck_motion(pusher_hit_seed):
    env = make("pdts/PusherDR-v0")
    low = _puck_travel(env, pusher_hit_seed, [0.01, 0.01])
    high = _puck_travel(env, pusher_hit_seed, [0.01, 0.025])
    assert low > 1.2 * high > 0.2
    assert env.unwrapped.model.dof_damping[-2:].tolist() == [0.025, 0.025]


def test_pusher_reward_uses_pre_step_distance():
    env = make("pdts/PusherDR-v0")
    obs, _ = env.reset(seed=0)
    action = np.array([0.5, -0.5, 1.0], dtype=np.float32)
    _, reward, _, _, info = env.step(action)
    pre_step_dist = np.linalg.norm(obs[8:10] - obs[10:12])
    expected = -0.1 * float(np.sum(action.astype(np.float64) ** 2)) - pre_step_dist
    assert reward == pytest.approx(expected)
    assert info["goal_dist"] == pytest.approx(pre_step_dist)


def test_pusher_near_reward_adds_the_weighted_pre_step_puck_fingertip_distance():
    plain, near = make("pdts/PusherDR-v0"), make("pdts/PusherDR-near-v0")
    actions = random_actions(plain, 30, seed=3)
    obs_p, rew_p, infos_p = rollout(plain, actions, seed=4)
    obs_n, rew_n, infos_n = rollout(near, actions, seed=4)
    np.testing.assert_array_equal(obs_p, obs_n)  # the term changes the reward, not the physics
    arm = np.array([info["arm_dist"] for info in infos_n[1:]])
    assert arm.min() > 0.0
    np.testing.assert_allclose(rew_n, rew_p - 0.5 * arm, rtol=0, atol=1e-12)
    # pre-step: the first step's term is the reset observation's puck-fingertip distance
    assert arm[0] == pytest.approx(np.linalg.norm(obs_n[0][8:10] - obs_n[0][6:8]))
    assert [i["is_success"] for i in infos_p[1:]] == [i["is_success"] for i in infos_n[1:]]
    copy_ = pickle.loads(pickle.dumps(near.unwrapped))  # SubprocVecEnv pickles the env
    assert copy_.reward_near_weight == 0.5 and plain.unwrapped.reward_near_weight == 0.0


def test_pusher_vel_observes_the_puck_velocity_after_the_authors_observation(pusher_hit_seed):
    plain, vel = make("pdts/PusherDR-v0"), make("pdts/PusherDR-vel-v0")
    assert vel.observation_space.shape == (14,)
    obs_p, rew_p, _ = rollout(plain, SWEEP, seed=pusher_hit_seed)
    obs_v, rew_v, _ = rollout(vel, SWEEP, seed=pusher_hit_seed)
    np.testing.assert_array_equal(obs_v[:, :12], obs_p)  # same physics, reward, first 12 entries
    np.testing.assert_array_equal(rew_v, rew_p)
    np.testing.assert_array_equal(obs_v[0, 12:], [0.0, 0.0])  # at rest after reset
    # the last two entries are the puck's velocity: on a step without a blow (the velocity
    # changes little) the puck moves by dt times it
    dt, v = vel.unwrapped.dt, obs_v[:, 12:]
    moved = obs_v[1:, 8:10] - obs_v[:-1, 8:10]
    sliding = np.abs(v[1:] - v[:-1]).max(axis=1) < 0.05
    assert np.abs(v).max() > 0.05 and sliding.sum() > 20  # the strike moves this puck
    assert np.abs(moved[sliding]).max() > 5e-3
    np.testing.assert_allclose(moved[sliding], dt * v[1:][sliding], atol=1e-3)
    copy_ = pickle.loads(pickle.dumps(vel.unwrapped))
    assert copy_.observation_space.shape == (14,)
    with pytest.raises(TypeError, match="`observe_puck_velocity` must be a bool"):
        PusherDR(observe_puck_velocity="yes")


@pytest.mark.parametrize("weight", [-0.1, float("nan"), float("inf")])
def test_pusher_rejects_a_bad_reward_near_weight(weight):
    with pytest.raises(ValueError, match="`reward_near_weight` must be a finite number >= 0"):
        PusherDR(reward_near_weight=weight)


def test_pusher_success_is_the_puck_on_the_goal_disc_after_the_step():
    env = make("pdts/PusherDR-v0")
    base = env.unwrapped
    assert base.goal_radius == pytest.approx(0.15)  # the goal disc of assets/pusher3dof.xml
    _, _, infos = rollout(env, random_actions(env, 20), seed=1)
    assert not any(info["is_success"] for info in infos[1:])  # starts > 0.45 from the goal
    for offset, on_goal in ((0.0, True), (0.14, True), (0.16, False)):
        obs, _ = env.reset(seed=2)
        qpos, qvel = base.data.qpos.copy(), base.data.qvel.copy()
        qpos[base._puck_qpos] = base.goal + [offset, 0.0]
        base.set_state(qpos, qvel)
        zero = np.zeros(3, np.float32)
        _, reward, _, _, info = env.step(zero)
        assert info["is_success"] is on_goal
        # the reward still reads the pre-step distance and ignores success
        assert reward == pytest.approx(-info["goal_dist"])
        assert info["goal_dist"] == pytest.approx(abs(offset), abs=1e-9)


# ---------------------------------------------------------------------------------------------
# ErgoReacher: per-joint force and velocity limits
# ---------------------------------------------------------------------------------------------
ERGO_ACTIONS = [np.array([0.8, -0.8, 0.8, -0.8], np.float32)] * 12 + [
    np.array([-0.8, 0.8, -0.8, 0.8], np.float32)
] * 12
ERGO_DEFAULT = np.array([1.0] * 4 + [18.0] * 4)


def _ergo_joints(env, task):
    obs, _, _ = rollout(env, ERGO_ACTIONS, seed=0, task=task)
    return obs[:, :4] * (np.pi / 2)  # joint angles (rad)


@pytest.mark.parametrize("dim", range(8))
def test_ergo_each_identifier_changes_its_joint(dim):
    env = make("pdts/ErgoReacherDR-v0")
    joint = dim % 4
    lo_value, hi_value = (0.1, 2.0) if dim < 4 else (2.0, 20.0)
    task_lo, task_hi = ERGO_DEFAULT.copy(), ERGO_DEFAULT.copy()
    task_lo[dim], task_hi[dim] = lo_value, hi_value
    q_lo, q_hi = _ergo_joints(env, task_lo), _ergo_joints(env, task_hi)
    assert np.max(np.abs(q_lo[:, joint] - q_hi[:, joint])) > 0.2  # rad


def test_ergo_limits_are_respected():
    env = make("pdts/ErgoReacherDR-v0")
    task = np.array([0.7, 1.3, 1.6, 2.0, 2.0, 5.0, 10.0, 20.0])
    env.reset(seed=0, options={"task": task})
    base = env.unwrapped
    np.testing.assert_array_equal(base.model.actuator_forcerange, np.c_[-task[:4], task[:4]])
    peak = np.zeros(4)
    for action in ERGO_ACTIONS:
        obs, *_ = env.step(action)
        peak = np.maximum(peak, np.abs(obs[4:8] * 20.0))
    assert np.all(peak < task[4:] * 1.15)  # the servo never commands more than v_max
    assert np.all(peak > task[4:] * 0.8)  # ... and reaches it on a large move


def test_ergo_reward_and_goal():
    env = make("pdts/ErgoReacherDR-v0")
    base = env.unwrapped
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        rel = base.goal - np.array([0.0, 0.0, 0.05])
        assert rel[0] == 0.0 and rel[2] >= 0.0 and 0.06 - 1e-9 <= np.linalg.norm(rel) <= 0.2 + 1e-9
        np.testing.assert_allclose(obs[8:10], rel[1:] / 0.22)
        _, reward, _, _, info = env.step(np.zeros(4, np.float32))
        dist = np.linalg.norm(base.tip - base.goal)
        assert info["goal_dist"] == pytest.approx(dist)
        assert reward == pytest.approx(1.0 if dist < 0.016 else -dist)


def test_ergo_success_is_the_tip_within_the_reward_radius():
    env = make("pdts/ErgoReacherDR-v0")
    base = env.unwrapped
    _, rewards, infos = rollout(env, random_actions(env, 30), seed=3)
    for reward, info in zip(rewards, infos[1:]):
        assert info["is_success"] is (info["goal_dist"] < 0.016)
        assert bool(reward == 1.0) is info["is_success"]
    env.reset(seed=4)
    hold = np.zeros(4, np.float32)
    for _ in range(30):  # settle at the zero target
        env.step(hold)
    base._goal = base.tip
    _, reward, _, _, info = env.step(hold)
    assert info["is_success"] is True and reward == 1.0
    base._goal = base.tip + [0.0, 0.02, 0.0]
    _, reward, _, _, info = env.step(hold)
    assert info["is_success"] is False and reward == pytest.approx(-info["goal_dist"])
