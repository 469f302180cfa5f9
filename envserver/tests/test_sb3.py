"""Stable-Baselines3 on the env: through a worker (PPO on the mock) and in-process (SAC on
the valve env, where torch's optimisers are created after the renderer's GL context)."""

import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_checker import check_env

from envserver.registration import MOCK_ID, VALVE_SCREW_ID
from envserver.sb3 import RemoteVecEnv, small_image_policy


def test_ppo_trains_through_a_worker(worker):
    address, _ = worker(MOCK_ID, 2, episode_steps=16)
    envs = RemoteVecEnv(address)
    try:
        model = PPO(
            "MultiInputPolicy",
            envs,
            policy_kwargs=small_image_policy(),
            n_steps=32,
            batch_size=32,
            n_epochs=1,
            seed=0,
        )
        model.learn(128)
        assert model.num_timesteps >= 128
        # Episodes ended on the way and SB3 saw their terminal observations.
        observations = envs.reset()
        actions, _ = model.predict(observations, deterministic=True)
        assert actions.shape == (2, 6)
        for _ in range(16):
            observations, rewards, dones, infos = envs.step(actions)
        assert dones.all()
        assert all("terminal_observation" in info for info in infos)
        assert all(info["TimeLimit.truncated"] for info in infos)
        assert all(0.0 <= info["success"] <= 1.0 for info in infos)
        assert rewards.dtype == np.float32
    finally:
        envs.close()


def test_remote_envs_say_what_they_cannot_do(worker):
    address, _ = worker(MOCK_ID, 2)
    envs = RemoteVecEnv(address)
    try:
        with pytest.raises(AttributeError, match="live in the worker"):
            envs.env_method("render")
        assert envs.env_is_wrapped(object) == [False, False]
    finally:
        envs.close()


def test_sac_trains_on_the_valve_env_in_process():
    import gymnasium as gym

    env = gym.make(VALVE_SCREW_ID)
    check_env(env.unwrapped, warn=False)
    model = SAC(
        "MultiInputPolicy",
        env,
        policy_kwargs=small_image_policy(),
        buffer_size=1000,
        learning_starts=100,
        batch_size=32,
        seed=0,
    )
    model.learn(200)
    assert model.num_timesteps == 200
    env.close()


def test_a_sac_then_a_ppo_from_the_same_policy_settings():
    """SB3's SAC writes ``use_sde`` into its policy_kwargs; each model gets its own dict,
    so a PPO built after a SAC does not inherit it."""
    import gymnasium as gym

    env = gym.make(MOCK_ID)
    SAC("MultiInputPolicy", env, policy_kwargs=small_image_policy(), buffer_size=100)
    model = PPO("MultiInputPolicy", env, policy_kwargs=small_image_policy(), n_steps=16)
    assert "use_sde" not in small_image_policy()
    assert model.policy is not None
    env.close()
