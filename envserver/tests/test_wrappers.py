"""Serving an env from pixels: rendering, frame stack and action repeat as env options."""

import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envserver.registration import MOCK_ID
from envserver.service import EnvService
from envserver.wrappers import FoldSeed, make_env


def test_pixels_stack_and_repeat_give_drq_s_observation():
    # The mock renders its frame (the square); served as a vector env, its pixels come only
    # from render().
    options = {"observation": "vector", "pixels": [16, 20], "frame_stack": 3}
    env = make_env(MOCK_ID, {**options, "action_repeat": 2})
    assert env.observation_space == gym.spaces.Box(0, 255, (16, 20, 9), np.uint8)
    first, _ = env.reset(seed=0)
    assert first.shape == (16, 20, 9) and first.dtype == np.uint8
    # A reset repeats its first frame; the square is drawn (not a blank frame).
    np.testing.assert_array_equal(first[..., :3], first[..., 6:])
    assert first[..., :3].std() > 1.0
    second, *_ = env.step(np.full(6, 0.5, np.float32))
    # The stack shifts by one frame: the newest of the reset is now in the middle.
    np.testing.assert_array_equal(second[..., 3:6], first[..., 6:])
    assert not np.array_equal(second[..., 6:], first[..., 6:])  # the square moved
    check_env(
        make_env(MOCK_ID, {"observation": "vector", "pixels": 16, "frame_stack": 2}).unwrapped
    )


def test_action_repeat_sums_the_rewards_of_the_repeated_steps():
    repeated = make_env("Pendulum-v1", {"action_repeat": 3})
    plain = gym.make("Pendulum-v1")
    repeated.reset(seed=4)
    plain.reset(seed=4)
    action = np.array([0.7], np.float32)
    rewards = [plain.step(action)[1] for _ in range(3)]
    observation, reward, *_ = repeated.step(action)
    assert reward == pytest.approx(sum(rewards))
    np.testing.assert_allclose(observation, plain.unwrapped._get_obs(), rtol=1e-6)
    # Pendulum's 200-step limit is 67 served steps.
    assert EnvService("Pendulum-v1", 1, {"action_repeat": 3}).spec().max_episode_steps == 67


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"frame_stack": 0}, "frame_stack must be an integer >= 1"),
        ({"action_repeat": 1.5}, "action_repeat must be an integer >= 1"),
        ({"pixels": [8]}, "pixels must be N or"),
        ({"frame_stack": 2}, "frame_stack stacks .* uint8 images"),
    ],
)
def test_bad_wrapper_options_are_named(options, message):
    with pytest.raises(ValueError, match=message):
        make_env("Pendulum-v1", options)


def test_a_dmc_id_without_shimmy_says_where_to_get_it(monkeypatch):
    # As in this venv, which holds the valve env's mujoco (dm-control lives in .venv-dmc).
    monkeypatch.setitem(sys.modules, "shimmy", None)
    with pytest.raises(gym.error.Error, match="scripts/setup_dmc.sh"):
        make_env("dm_control/cartpole-swingup-v0", {"pixels": 84})


class _Only32BitSeeds(gym.Wrapper):
    """dm_control's rule, on Pendulum: a reset seed outside [0, 2**32) is refused."""

    def reset(self, *, seed=None, options=None):
        if seed is not None and not 0 <= seed < 2**32:
            raise ValueError("Seed must be between 0 and 2**32 - 1")
        return self.env.reset(seed=seed, options=options)


def test_a_dmc_env_takes_any_int64_seed_folded_into_its_range():
    folded = FoldSeed(_Only32BitSeeds(gym.make("Pendulum-v1")))
    for seed in (-1, 2**63 - 1, 6705506247848403057):
        first, _ = folded.reset(seed=seed)
        again, _ = folded.reset(seed=seed)
        np.testing.assert_array_equal(first, again)
    with pytest.raises(ValueError, match="2\\*\\*32"):
        _Only32BitSeeds(gym.make("Pendulum-v1")).reset(seed=-1)
    # Distinct seeds stay distinct episodes.
    a, _ = folded.reset(seed=-1)
    b, _ = folded.reset(seed=-2)
    assert not np.array_equal(a, b)
