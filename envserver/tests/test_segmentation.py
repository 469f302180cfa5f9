"""The valve env's part segmentation and the replay of an explained episode."""

import numpy as np
import pytest

from envserver.registration import VALVE_SCREW_ID
from envserver.segmentation import ReplayError, crc32c, replay_parts
from envserver.valve_env import SEGMENT_PARTS


def test_crc32c_is_castagnolis():
    # The check value of CRC-32C (RFC 3720), and the empty input.
    assert crc32c(b"123456789") == 0xE3069283
    assert crc32c(b"") == 0


def test_every_pixel_shows_a_declared_part(make_env):
    env = make_env(scenario="base")
    assert env.unwrapped.metadata["segment_parts"] == SEGMENT_PARTS
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(30):
        env.step(rng.uniform(0, 1, 6).astype(np.float32))
        parts = env.unwrapped.part_segmentation()
        assert parts.shape == (32, 32) and parts.dtype == np.uint8
        assert parts.max() < len(SEGMENT_PARTS)
        seen |= {SEGMENT_PARTS[i] for i in np.unique(parts)}
    # The top-down camera sees the floor, the valve with its marker, and the fingertips
    # once the claw moves.
    assert {"floor", "valve", "marker", "fingertips"} <= seen


def test_a_removed_marker_shows_no_marker_pixels(make_env):
    env = make_env(scenario="object_change", object_change={"marker_modes": ["remove"]})
    env.reset(seed=1)
    parts = env.unwrapped.part_segmentation()
    assert (parts == SEGMENT_PARTS.index("marker")).sum() == 0
    base = make_env(scenario="base")
    base.reset(seed=1)
    assert (base.unwrapped.part_segmentation() == SEGMENT_PARTS.index("marker")).sum() > 0


def played(make_env, scenario, seed, steps=12):
    """An episode as `vacm saliency` records it: actions and frame checksums, and the
    segmentation seen while playing it."""
    env = make_env(scenario=scenario)
    env.reset(seed=0)  # the worker's probe reset
    observation, _ = env.reset(seed=seed, options={"scenario": scenario})
    rng = np.random.default_rng(seed)
    actions, crcs, masks = [], [], []
    for _ in range(steps):
        crcs.append(crc32c(observation["image"].tobytes()))
        masks.append(env.unwrapped.part_segmentation())
        action = rng.uniform(0, 1, 6).astype(np.float32)
        actions.append(action.tolist())
        observation, *_ = env.step(action)
    return actions, crcs, np.stack(masks)


@pytest.mark.parametrize("scenario", ["base", "env_dynamics"])
def test_a_replay_segments_the_recorded_frames(make_env, scenario):
    actions, crcs, masks = played(make_env, scenario, seed=11)
    replayed = replay_parts(VALVE_SCREW_ID, [], scenario, 11, actions, crcs)
    assert replayed.names == SEGMENT_PARTS
    np.testing.assert_array_equal(replayed.masks, masks)


def test_a_replay_that_drifts_is_an_error(make_env):
    # Another seed: env_dynamics draws other lights and textures (base would not differ).
    actions, crcs, _ = played(make_env, "env_dynamics", seed=11, steps=4)
    with pytest.raises(ReplayError, match="step 0: the replayed frame differs"):
        replay_parts(VALVE_SCREW_ID, [], "env_dynamics", 12, actions, crcs)
    # Another action at step 1: the frame of step 2 differs.
    changed = [actions[0], [1 - a for a in actions[1]], *actions[2:]]
    with pytest.raises(ReplayError, match="step 2"):
        replay_parts(VALVE_SCREW_ID, [], "env_dynamics", 11, changed, crcs)
    with pytest.raises(ReplayError, match="4 actions but 3"):
        replay_parts(VALVE_SCREW_ID, [], "env_dynamics", 11, actions, crcs[:3])


def test_an_env_without_parts_cannot_be_replayed():
    from envserver.registration import MOCK_ID

    with pytest.raises(ReplayError, match="declares no segment_parts"):
        replay_parts(MOCK_ID, [], "base", 0, [], [])
