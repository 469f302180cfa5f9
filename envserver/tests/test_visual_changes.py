"""Visual changes: what they alter, what they leave alone, and their seeding."""

import mujoco
import numpy as np
import pytest
from conftest import random_actions, rollout

from envserver.ablations import MEMBERS, member_env_kwargs, member_options
from envserver.ablations import lines as ablation_lines
from envserver.policies import gait_action
from envserver.visual_changes import (
    SCENARIOS,
    TEXTURE_PATTERNS,
    UNSEEN_TEXTURE_PATTERNS,
    UnseenTexturesConfig,
    make_texture,
    texture_bank,
)


def valve_mask(env) -> np.ndarray:
    """Pixels showing the valve body (its geoms and its marker) in the current state."""
    base = env.unwrapped
    model = base.model
    valve = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "valve")
    types, ids = base.renderer.segment(base.data)
    geom = types == mujoco.mjtObj.mjOBJ_GEOM
    site = types == mujoco.mjtObj.mjOBJ_SITE
    on_valve = np.zeros(types.shape, bool)
    on_valve[geom] = model.geom_bodyid[ids[geom]] == valve
    on_valve[site] = model.site_bodyid[ids[site]] == valve
    return on_valve


def floor_mask(env) -> np.ndarray:
    base = env.unwrapped
    floor = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    types, ids = base.renderer.segment(base.data)
    return (types == mujoco.mjtObj.mjOBJ_GEOM) & (ids == floor)


def test_object_change_alters_the_valve_and_only_the_valve(make_env):
    base_env, changed_env = make_env(), make_env(scenario="object_change")
    for seed in range(8):
        plain, _ = base_env.reset(seed=seed)
        changed, info = changed_env.reset(seed=seed)
        on_valve = valve_mask(base_env)
        assert on_valve.sum() > 50
        diff = np.abs(plain["image"].astype(int) - changed["image"]).max(axis=2)
        assert diff[on_valve].max() > 20, f"seed {seed}: {info['visual']}"
        # Off the valve (the cover may overhang its arm by a pixel): the same picture.
        assert (diff[~on_valve] == 0).mean() > 0.98, f"seed {seed}: {info['visual']}"


def test_object_change_is_drawn_once_per_episode(make_env):
    env = make_env(scenario="object_change")
    _, first = env.reset(seed=4)
    for action in random_actions(env.action_space, 10, seed=0):
        info = env.step(action)[4]
        assert info["visual"] == first["visual"]
    drawn = [env.reset(seed=seed)[1]["visual"] for seed in range(6)]
    assert len({repr(d) for d in drawn}) == 6


def test_env_dynamics_changes_the_background_every_step(make_env):
    env = make_env(scenario="env_dynamics")
    previous, _ = env.reset(seed=0)
    previous_floor = floor_mask(env)
    for action in random_actions(env.action_space, 20, seed=1):
        observation = env.step(action)[0]
        floor = floor_mask(env) & previous_floor
        assert floor.sum() > 100
        diff = np.abs(observation["image"].astype(int) - previous["image"])[floor]
        assert diff.mean() > 2.0
        previous, previous_floor = observation, floor_mask(env)


def test_base_background_is_still_between_steps(make_env):
    """Control for the test above: without dynamics the floor does not change."""
    env = make_env()
    previous, _ = env.reset(seed=0)
    previous_floor = floor_mask(env)
    for action in random_actions(env.action_space, 5, seed=1):
        observation = env.step(action)[0]
        floor = floor_mask(env) & previous_floor
        diff = np.abs(observation["image"].astype(int) - previous["image"])[floor]
        assert diff.mean() < 0.5
        previous, previous_floor = observation, floor_mask(env)


def test_change_every_holds_the_draw(make_env):
    env = make_env(scenario="env_dynamics", env_dynamics={"change_every": 4})
    _, info = env.reset(seed=0)
    params = [info["visual"]] + [env.step(env.action_space.sample())[4]["visual"] for _ in range(8)]
    # Draws at reset and at steps 4 and 8.
    assert params[0] == params[1] == params[2] == params[3]
    assert params[4] == params[5] == params[6] == params[7]
    assert params[3] != params[4] and params[7] != params[8]


def test_scenarios_never_change_the_valve_trajectory(make_env):
    actions = None
    runs = {}
    for scenario in SCENARIOS:
        env = make_env(scenario=scenario, action_mode="robel")
        if actions is None:
            # The scripted gait, jittered: the valve turns, and not in a fixed pattern.
            noise = random_actions(env.action_space, 80, seed=5)
            actions = [np.clip(gait_action(env, t) + 0.2 * n, -1, 1) for t, n in enumerate(noise)]
        frames, joints, infos, rewards = rollout(env, actions, seed=9)
        runs[scenario] = (frames, joints, [i["valve_angle"] for i in infos], rewards)
    for scenario in SCENARIOS[1:]:
        np.testing.assert_array_equal(runs[scenario][1], runs["base"][1])
        assert runs[scenario][2] == runs["base"][2]
        np.testing.assert_array_equal(runs[scenario][3], runs["base"][3])
        assert np.abs(runs[scenario][0].astype(int) - runs["base"][0]).mean() > 1
    assert max(abs(a) for a in runs["base"][2]) > 1.0  # the valve did turn


def test_families_take_options(make_env):
    removed = make_env(
        scenario="object_change",
        object_change={
            "marker_modes": ("remove",),
            "valve_recolor_prob": 0,
            "valve_texture_prob": 0,
        },
    )
    plain = make_env()
    for seed in range(3):
        info = removed.reset(seed=seed)[1]
        assert info["visual"] == {"marker_mode": "remove"}
    # No marker: the valve shows no blue.
    image = removed.reset(seed=0)[0]["image"].astype(int)
    blue = (image[..., 2] > 100) & (image[..., 0] < 60) & (image[..., 1] < 60)
    plain_image = plain.reset(seed=0)[0]["image"].astype(int)
    plain_blue = (
        (plain_image[..., 2] > 100) & (plain_image[..., 0] < 60) & (plain_image[..., 1] < 60)
    )
    assert plain_blue.sum() > 5 and blue.sum() == 0
    # Dimmer lights than the default family can reach.
    dark = make_env(scenario="env_dynamics", env_dynamics={"light_intensity": (0.0, 0.05)})
    bright = make_env(scenario="env_dynamics")
    assert dark.reset(seed=0)[0]["image"].mean() < bright.reset(seed=0)[0]["image"].mean() / 2


def test_texture_banks_are_seeded():
    a, b, c = texture_bank(2, 4), texture_bank(2, 4), texture_bank(3, 4)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, z) for x, z in zip(a, c, strict=True))
    assert all(t.shape == (64, 64, 3) and t.dtype == np.uint8 for t in a)


def test_unseen_texture_bank_changes_frames(make_env):
    seen = make_env(scenario="env_dynamics", env_dynamics={"floor_texture_prob": 1.0})
    unseen = make_env(
        scenario="env_dynamics", env_dynamics={"floor_texture_prob": 1.0, "texture_bank_seed": 99}
    )
    a, b = seen.reset(seed=0)[0]["image"], unseen.reset(seed=0)[0]["image"]
    assert np.abs(a.astype(int) - b).mean() > 1


def test_unseen_textures_dress_the_valve_and_the_floor_once_per_episode(make_env):
    base_env, unseen_env = make_env(), make_env(scenario="unseen_textures")
    for seed in range(4):
        plain, _ = base_env.reset(seed=seed)
        dressed, info = unseen_env.reset(seed=seed)
        assert info["visual"].keys() == {"valve_texture", "floor_texture", "floor_repeat"}
        diff = np.abs(plain["image"].astype(int) - dressed["image"]).max(axis=2)
        for mask in (valve_mask(base_env), floor_mask(base_env)):
            assert mask.sum() > 50 and (diff[mask] > 10).mean() > 0.2, f"seed {seed}"
        for action in random_actions(unseen_env.action_space, 5, seed=seed):
            assert unseen_env.step(action)[4]["visual"] == info["visual"]
    # Off: the base scene, pixel for pixel.
    bare = make_env(
        scenario="unseen_textures",
        unseen_textures={"valve_texture_prob": 0.0, "floor_texture_prob": 0.0},
    )
    np.testing.assert_array_equal(
        bare.reset(seed=0)[0]["image"], base_env.reset(seed=0)[0]["image"]
    )


def test_unseen_patterns_are_drawn_by_no_other_family():
    assert not set(UNSEEN_TEXTURE_PATTERNS) & set(TEXTURE_PATTERNS)
    # Each pattern is a two-colour picture with both colours present, and not another's.
    for pattern in UNSEEN_TEXTURE_PATTERNS:
        texture = make_texture(np.random.default_rng(0), patterns=(pattern,))
        assert len(np.unique(texture.reshape(-1, 3), axis=0)) == 2, pattern
    unseen = texture_bank(3, 8, UNSEEN_TEXTURE_PATTERNS)
    for seen in texture_bank(1, 8) + texture_bank(2, 16):
        assert all(not np.array_equal(seen, u) for u in unseen)
    with pytest.raises(ValueError, match="patterns must be a non-empty subset"):
        UnseenTexturesConfig(patterns=("checker",))


@pytest.mark.parametrize("scenario", ["object_change", "env_dynamics", "unseen_textures"])
def test_different_seeds_give_different_frames(make_env, scenario):
    env = make_env(scenario=scenario)
    frames = [env.reset(seed=seed)[0]["image"] for seed in range(4)]
    assert len({f.tobytes() for f in frames}) == 4


def test_identity_members_draw_the_base_scene(make_env):
    """The ablations' control: each family with every member at its identity renders the
    base frames exactly, and every single member turned on changes them."""
    base = make_env()
    actions = random_actions(base.action_space, 6, seed=3)
    frames = rollout(base, actions, seed=4)[0]
    for family, members in MEMBERS.items():
        for member in members:
            env = make_env(scenario=family, **member_env_kwargs(family, member))
            if member == "none":
                np.testing.assert_array_equal(rollout(env, actions, seed=4)[0], frames)
            else:
                # The base scene's first frame is the same for every seed; the valve's two
                # members fire with p = 0.5 and 0.3, so one of eight seeds must draw them.
                changes = [
                    np.abs(env.reset(seed=seed)[0]["image"].astype(int) - frames[0]).mean()
                    for seed in range(8)
                ]
                assert max(changes) > 0.2, (family, member, changes)


def test_ablation_lines_name_each_member_once():
    names = [line.split()[0] for line in ablation_lines()]
    assert len(names) == len(set(names)) == sum(len(m) for m in MEMBERS.values())
    with pytest.raises(ValueError, match="unknown member"):
        member_options("env_dynamics", "fog")
