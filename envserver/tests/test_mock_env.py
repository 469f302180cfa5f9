"""vacm/Mock-v0: the valve env's spaces, cheap, deterministic, solvable only from pixels."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envserver import mock_env
from envserver.registration import MOCK_ID, VALVE_SCREW_ID
from envserver.visual_changes import SCENARIOS


def square_position(image: np.ndarray) -> np.ndarray:
    """Reads p back from the image: an oracle for a policy that uses its pixels."""
    background = image[0, 0].astype(int)
    differs = np.abs(image.astype(int) - background).sum(axis=2) > 0
    rows, cols = np.nonzero(differs)
    span = mock_env.IMAGE_SIZE - 2 * mock_env.MARGIN - mock_env.SQUARE
    return (np.array([cols.min(), rows.min()]) - mock_env.MARGIN) / span


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_check_env(scenario):
    env = gym.make(MOCK_ID, scenario=scenario)
    check_env(env.unwrapped)
    env.close()


def test_same_spaces_as_the_valve_env():
    mock, valve = gym.make(MOCK_ID), gym.make(VALVE_SCREW_ID)
    assert mock.observation_space == valve.observation_space
    assert mock.action_space == valve.action_space
    valve.close()


def test_deterministic_per_seed():
    a, b = gym.make(MOCK_ID, scenario="env_dynamics"), gym.make(MOCK_ID, scenario="env_dynamics")
    for env in (a, b):
        env.action_space.seed(0)
    oa, ob = a.reset(seed=5)[0], b.reset(seed=5)[0]
    np.testing.assert_array_equal(oa["image"], ob["image"])
    for _ in range(20):
        action = a.action_space.sample()
        b.action_space.sample()
        sa, sb = a.step(action), b.step(action)
        np.testing.assert_array_equal(sa[0]["image"], sb[0]["image"])
        assert sa[1] == sb[1]


def mean_success(policy, steps=2000, seed=0) -> float:
    """Mean ``info["success"]`` of ``policy(image, rng)`` over ``steps`` mock steps."""
    env = gym.make(MOCK_ID)
    rng = np.random.default_rng(seed)
    observation, _ = env.reset(seed=seed)
    successes = []
    for _ in range(steps):
        observation, _, _, truncated, info = env.step(policy(observation["image"], rng))
        successes.append(info["success"])
        if truncated:
            observation, _ = env.reset()
    return float(np.mean(successes))


def test_only_a_policy_that_reads_the_image_does_well():
    """The documented yardsticks, measured through the env: reading the square scores ~1,
    the best blind policy BLIND_OPTIMUM, uniform actions RANDOM_SUCCESS."""
    seeing = mean_success(lambda image, _: np.concatenate([square_position(image), [0.5] * 4]))
    blind = mean_success(lambda image, _: np.full(6, 0.5))
    random = mean_success(lambda image, rng: rng.uniform(0, 1, 6))
    assert seeing > 0.97
    assert blind == pytest.approx(mock_env.BLIND_OPTIMUM, abs=0.02)
    assert random == pytest.approx(mock_env.RANDOM_SUCCESS, abs=0.02)
    # No constant action beats the blind optimum: the centre is the best guess.
    for corner in (0.25, 0.4, 0.6):
        assert mean_success(lambda image, _, c=corner: np.full(6, c)) < blind


def test_joints_say_nothing_about_the_square():
    env = gym.make(MOCK_ID)
    joints, positions = [], []
    observation, _ = env.reset(seed=1)
    for _ in range(320):
        joints.append(observation["joints"])
        positions.append(square_position(observation["image"]))
        observation, *_, truncated, _ = env.step(np.full(6, 0.5))
        if truncated:
            observation, _ = env.reset()
    correlation = np.corrcoef(np.array(joints).T, np.array(positions).T)[:9, 9:]
    assert np.abs(correlation).max() < 0.25


def test_bad_input_and_fault_injection():
    env = gym.make(MOCK_ID, fail_at_step=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(6, np.nan))
    env.step(np.full(6, 0.5))
    with pytest.raises(RuntimeError, match="injected at step 2"):
        env.step(np.full(6, 0.5))
    with pytest.raises(ValueError, match="unknown scenario"):
        gym.make(MOCK_ID, scenario="fog")


@pytest.mark.parametrize("observation", mock_env.OBSERVATIONS)
def test_every_observation_shape_passes_check_env(observation):
    env = gym.make(MOCK_ID, observation=observation)
    check_env(env.unwrapped)
    env.close()


def test_each_shape_shows_the_square_and_only_there():
    """The image-only mock's frame and the vector mock's first two entries carry p, and the
    vector's clock entries say nothing about it: each shape is solvable only by its input."""
    image_env = gym.make(MOCK_ID, observation="image")
    vector_env = gym.make(MOCK_ID, observation="vector")
    dict_env = gym.make(MOCK_ID)
    frame, _ = image_env.reset(seed=3)
    vector, _ = vector_env.reset(seed=3)
    full, _ = dict_env.reset(seed=3)
    np.testing.assert_array_equal(frame, full["image"])
    np.testing.assert_allclose((vector[:2] + 1) / 2, square_position(frame), atol=0.05)
    clocks, positions = [], []
    for _ in range(320):
        vector, *_, truncated, _ = vector_env.step(np.full(6, 0.5))
        clocks.append(vector[2:])
        positions.append(vector[:2])
        if truncated:
            vector, _ = vector_env.reset()
    correlation = np.corrcoef(np.array(clocks).T, np.array(positions).T)[:2, 2:]
    assert np.abs(correlation).max() < 0.25
    with pytest.raises(ValueError, match="unknown observation"):
        gym.make(MOCK_ID, observation="audio")
