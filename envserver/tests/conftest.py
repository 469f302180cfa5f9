import gymnasium as gym
import numpy as np
import pytest

import envserver  # noqa: F401  (registers the env)
from envserver.registration import MOCK_ID, VALVE_SCREW_ID
from envserver.service import EnvService, make_server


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


@pytest.fixture
def worker():
    """Starts in-process workers on free loopback ports; stops them after the test."""
    started = []

    def start(env_id=MOCK_ID, num_envs=2, **kwargs):
        service = EnvService(env_id, num_envs, kwargs)
        server, port, _ = make_server(service, "127.0.0.1", 0)
        started.append((server, service))
        return f"127.0.0.1:{port}", service

    yield start
    for server, service in started:
        service.begin_shutdown()
        server.stop(grace=0).wait()
        service.close()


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
