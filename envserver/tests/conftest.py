import gymnasium as gym
import numpy as np
import pytest

import envserver  # noqa: F401  (registers the env)
from envserver.registration import VALVE_SCREW_ID


@pytest.fixture
def make_env():
    """Makes valve envs and closes them after the test."""
    made = []

    def make(**kwargs):
        env = gym.make(VALVE_SCREW_ID, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


def random_actions(space, count: int, seed: int) -> list[np.ndarray]:
    space.seed(seed)
    return [space.sample() for _ in range(count)]


def rollout(env, actions, seed: int):
    """Frames, joints, infos and rewards of one seeded episode under fixed actions."""
    observation, info = env.reset(seed=seed)
    frames, joints, infos, rewards = [observation["image"]], [observation["joints"]], [info], []
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        frames.append(observation["image"])
        joints.append(observation["joints"])
        infos.append(info)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(frames), np.array(joints), infos, np.array(rewards)
