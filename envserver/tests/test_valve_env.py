"""The valve env's task: API, physics, reward, success rate, bounds and bad input."""

import ast
import re

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import random_actions, rollout
from gymnasium.utils.env_checker import check_env

from envserver import assets
from envserver.policies import gait_action
from envserver.valve_env import (
    CONTROL_DT,
    EPISODE_STEPS,
    FLEXION_SYNERGY,
    FRAME_SKIP,
    JOINT_RANGES,
    MAX_JOINT_SPEED,
    RESET_POSE,
    TARGET_VELOCITY,
    success_rate,
    task_reward,
    wrap_angle,
)
from envserver.visual_changes import SCENARIOS


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("action_mode", ["paper", "robel"])
def test_check_env_passes(make_env, scenario, action_mode):
    env = make_env(scenario=scenario, action_mode=action_mode)
    check_env(env.unwrapped, skip_render_check=False)


def test_spaces(make_env):
    env = make_env()
    assert env.action_space == gym.spaces.Box(0, 1, (6,), np.float32)
    assert env.observation_space["image"] == gym.spaces.Box(0, 255, (32, 32, 3), np.uint8)
    assert env.observation_space["joints"].shape == (9,)
    assert env.observation_space["joints"].dtype == np.float32
    robel = make_env(action_mode="robel", image_size=(24, 40))
    assert robel.action_space == gym.spaces.Box(-1, 1, (9,), np.float32)
    assert robel.observation_space["image"].shape == (24, 40, 3)
    assert robel.reset(seed=0)[0]["image"].shape == (24, 40, 3)


def test_entry_point_module_syntax():
    env = gym.make("envserver:vacm/ValveScrew-v0")
    try:
        assert env.reset(seed=0)[0]["image"].shape == (32, 32, 3)
    finally:
        env.close()


def test_same_seed_same_everything_across_instances(make_env):
    for scenario in SCENARIOS:
        first, second = make_env(scenario=scenario), make_env(scenario=scenario)
        actions = random_actions(first.action_space, 30, seed=3)
        a, b = rollout(first, actions, seed=11), rollout(second, actions, seed=11)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert a[2] == b[2]
        np.testing.assert_array_equal(a[3], b[3])


def test_reward_and_success_hand_computed():
    # Inside both bonuses: -5 * 0.05 + 10 + 50.
    assert task_reward(0.05) == pytest.approx(59.75)
    assert task_reward(-0.05) == pytest.approx(59.75)
    # Inside the 0.25 bonus only.
    assert task_reward(0.2) == pytest.approx(9.0)
    # Thresholds are strict.
    assert task_reward(0.1) == pytest.approx(-0.5 + 10)
    assert task_reward(0.25) == pytest.approx(-1.25)
    assert task_reward(-np.pi) == pytest.approx(-5 * np.pi)
    assert success_rate(0.0) == 1.0
    assert success_rate(np.pi / 2) == pytest.approx(0.5)
    assert success_rate(-np.pi) == pytest.approx(0.0)
    # Wrap-around at +-pi: 2 pi + 0.05 is 0.05; pi + 0.1 is -pi + 0.1.
    assert wrap_angle(2 * np.pi + 0.05) == pytest.approx(0.05)
    assert wrap_angle(np.pi + 0.1) == pytest.approx(-np.pi + 0.1)
    assert wrap_angle(-np.pi - 0.1) == pytest.approx(np.pi - 0.1)
    assert task_reward(wrap_angle(2 * np.pi - 0.03)) == pytest.approx(-0.15 + 60)
    assert success_rate(wrap_angle(np.pi + 0.1)) == pytest.approx(0.1 / np.pi)


def test_step_reward_and_info_follow_the_state(make_env):
    env = make_env()
    env.reset(seed=0)
    for action in random_actions(env.action_space, 20, seed=0):
        _, reward, terminated, _, info = env.step(action)
        error = wrap_angle(info["target_angle"] - info["valve_angle"])
        assert info["target_error"] == pytest.approx(error)
        assert reward == pytest.approx(task_reward(error))
        assert info["success"] == pytest.approx(1 - abs(error) / np.pi)
        assert not terminated
    # The privileged state the env declares for the critic, from the same angles.
    valve, target = info["valve_angle"], info["target_angle"]
    assert info["valve_angle_cos"] == pytest.approx(np.cos(valve))
    assert info["target_angle_sin"] == pytest.approx(np.sin(target))
    assert info["valve_angle_sin3"] == pytest.approx(np.sin(3 * valve))
    assert set(env.unwrapped.metadata["critic_info_keys"]) <= set(info)


def test_wrapped_error_when_valve_is_a_turn_behind(make_env):
    env = make_env()
    env.reset(seed=0)
    base = env.unwrapped
    # Put the valve one full turn minus 0.05 rad behind a target at 0.05 after the step.
    base.data.qpos[base._valve_qpos] = 0.05 - 2 * np.pi + 0.02
    mujoco.mj_forward(base.model, base.data)
    _, reward, _, _, info = env.step(np.full(6, 0.5))
    expected = wrap_angle(info["target_angle"] - info["valve_angle"])
    assert abs(expected) < 0.5  # wrapped, not ~2 pi
    assert info["target_error"] == pytest.approx(expected)
    assert reward == pytest.approx(task_reward(expected))


def test_target_moves_and_episode_truncates_at_80(make_env):
    env = make_env()
    _, info = env.reset(seed=0)
    assert info["target_angle"] == 0.0
    for step in range(1, EPISODE_STEPS + 1):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert info["target_angle"] == pytest.approx(TARGET_VELOCITY * CONTROL_DT * step)
        assert info["step"] == step
        assert not terminated
        assert truncated == (step == EPISODE_STEPS)
    assert pytest.approx(0.05) == TARGET_VELOCITY * CONTROL_DT
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())


def test_episode_steps_option(make_env):
    env = make_env(episode_steps=5)
    env.reset(seed=0)
    truncations = [env.step(env.action_space.sample())[3] for _ in range(5)]
    assert truncations == [False, False, False, False, True]


def test_valve_angle_is_not_observed(make_env):
    env = make_env()
    observation, _ = env.reset(seed=0)
    assert set(observation) == {"image", "joints"}
    base = env.unwrapped
    np.testing.assert_allclose(observation["joints"], RESET_POSE, atol=1e-6)
    # Turning the valve by hand changes the image but not the joints.
    base.data.qpos[base._valve_qpos] = 1.0
    mujoco.mj_forward(base.model, base.data)
    turned = base._observe()
    np.testing.assert_array_equal(turned["joints"], observation["joints"])
    assert np.abs(turned["image"].astype(int) - observation["image"]).sum() > 0


def test_physics_is_robels(make_env):
    """The env's model (with LOD meshes and visual-change additions) moves exactly like
    ROBEL's unmodified scene under the same controls."""
    env = make_env(action_mode="robel")
    env.reset(seed=0)
    base = env.unwrapped
    raw = mujoco.MjModel.from_xml_path(str(assets.valve_scene_path()))
    data = mujoco.MjData(raw)
    data.qpos[:9] = RESET_POSE
    mujoco.mj_forward(raw, data)
    for step in range(30):
        env.step(gait_action(env, step))
        data.ctrl[:9] = base.data.ctrl[:9]
        mujoco.mj_step(raw, data, nstep=FRAME_SKIP)
        np.testing.assert_array_equal(data.qpos[:9], base.data.qpos[:9])
        assert data.qpos[-1] == base.data.qpos[-1]


def test_joint_targets_bounded_like_robel(make_env):
    env = make_env(action_mode="robel")
    env.reset(seed=0)
    base = env.unwrapped
    env.step(np.ones(9, np.float32))
    ctrl = base.data.ctrl[:9]
    assert np.all(ctrl <= JOINT_RANGES[:, 1] + 1e-12)
    # From rest at the reset pose, one step moves a target at most 2 pi/3 rad/s x 0.1 s.
    assert np.all(np.abs(ctrl - RESET_POSE) <= MAX_JOINT_SPEED * CONTROL_DT + 1e-9)
    assert np.isclose(np.abs(ctrl - RESET_POSE).max(), MAX_JOINT_SPEED * CONTROL_DT)


def robels_dclaw_qpos_range() -> np.ndarray:
    """The D'Claw group's qpos_range as ROBEL's own source states it (robel 0.1.2,
    robel/dclaw/base_env.py, BaseDClawEnv._configure_robot), read without importing robel."""
    source = (assets.robel_package_dir() / "dclaw" / "base_env.py").read_text()
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "qpos_range":
            expression = ast.unparse(node.value)
            if "PI / 3" in expression:  # the claw's group, not the object's
                return np.array(eval(expression, {"PI": np.pi}))  # noqa: S307 (ROBEL's literal)
    raise AssertionError("no D'Claw qpos_range in ROBEL's base_env.py")


def test_joint_ranges_are_robels_group_config():
    np.testing.assert_allclose(JOINT_RANGES, robels_dclaw_qpos_range())


def test_robel_mode_denormalises_onto_qpos_range_as_robel(make_env):
    """ROBEL's group_config: in joint-position control the action range is the qpos_range,
    so action -1, 0, 1 is its low end, centre and high end (not the actuators' ctrlrange)."""
    base = make_env(action_mode="robel").unwrapped
    ranges = robels_dclaw_qpos_range()
    np.testing.assert_allclose(base.joint_targets(-np.ones(9)), ranges[:, 0])
    np.testing.assert_allclose(base.joint_targets(np.ones(9)), ranges[:, 1])
    np.testing.assert_allclose(base.joint_targets(np.zeros(9)), ranges.mean(axis=1), atol=1e-12)
    middle = base.joint_targets(np.full(9, 0.5))[1::3]
    np.testing.assert_allclose(middle, np.pi / 6)  # ctrlrange's 1.57 would give 0.785
    assert not np.allclose(base.model.actuator_ctrlrange[1:9:3, 1], np.pi / 3)


def test_paper_action_is_abduction_and_flexion_with_the_synergy(make_env):
    base = make_env().unwrapped
    targets = base.joint_targets(np.array([0.0, 1.0, 1.0, 0.0, 0.5, 0.5]))
    np.testing.assert_allclose(targets[0::3], [-0.48, 0.48, 0.0], atol=1e-12)
    np.testing.assert_allclose(targets[1::3], [np.pi / 3, -np.pi / 3, 0.0], atol=1e-12)
    np.testing.assert_allclose(targets[2::3], FLEXION_SYNERGY * targets[1::3])
    # Every flexion keeps the bottom joint inside its range.
    assert np.all(np.abs(FLEXION_SYNERGY * JOINT_RANGES[1::3, 1]) <= JOINT_RANGES[2::3, 1])


@pytest.mark.parametrize("action_mode", ["paper", "robel"])
def test_action_for_targets_inverts_the_map(make_env, action_mode):
    base = make_env(action_mode=action_mode).unwrapped
    action = base.action_space.sample()
    np.testing.assert_allclose(
        base.action_for_targets(base.joint_targets(action)), action, atol=1e-6
    )


def test_paper_mode_refuses_targets_off_the_synergy(make_env):
    base = make_env().unwrapped
    with pytest.raises(ValueError, match=r"finger\(s\) \[1\] have bottom"):
        base.action_for_targets(np.array([0, 0.4, -0.5, 0, 0.4, 0.3, 0, 0.4, -0.5]))


def test_scripted_gait_plays_the_same_in_both_modes(make_env):
    """The gait's joint targets reach the claw unchanged through either action map."""
    paper, robel = make_env(), make_env(action_mode="robel")
    paper.reset(seed=0)
    robel.reset(seed=0)
    for step in range(EPISODE_STEPS):
        paper.step(gait_action(paper, step))
        robel.step(gait_action(robel, step))
        np.testing.assert_allclose(
            paper.unwrapped.data.ctrl[:9], robel.unwrapped.data.ctrl[:9], atol=1e-6
        )


def test_out_of_bounds_actions_are_clipped(make_env):
    clipped, reference = make_env(), make_env()
    clipped.reset(seed=0)
    reference.reset(seed=0)
    wild = np.array([5.0, -3.0, 1.5, -0.5, 100.0, 0.5])
    a = clipped.step(wild)
    b = reference.step(np.clip(wild, 0, 1))
    np.testing.assert_array_equal(a[0]["joints"], b[0]["joints"])
    np.testing.assert_array_equal(a[0]["image"], b[0]["image"])
    assert a[1] == b[1]


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(5), r"shape \(5,\), expected \(6,\)"),
        (np.zeros((2, 6)), r"shape \(2, 6\)"),
        (np.array([0.1, np.nan, 0.1, 0.1, 0.1, 0.1]), r"NaN or infinite .*\[1\]"),
        (np.array([0.1, 0.1, 0.1, np.inf, 0.1, -np.inf]), r"NaN or infinite .*\[3, 5\]"),
        ("left", "numeric"),
    ],
)
def test_bad_actions_raise_clear_errors(make_env, action, message):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    # The env still works afterwards.
    env.step(np.full(6, 0.5))


def test_step_before_reset_is_an_error(make_env):
    env = make_env()
    with pytest.raises(RuntimeError, match="before reset"):
        env.unwrapped.step(np.zeros(6))


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"scenario": "fog"}, ValueError, "unknown scenario 'fog'"),
        ({"action_mode": "torque"}, ValueError, "unknown action_mode 'torque'"),
        ({"render_quality": "ultra"}, ValueError, "unknown render_quality 'ultra'"),
        ({"camera": "nope"}, ValueError, "unknown camera 'nope'"),
        (
            {"object_change": {"marker": 1}},
            ValueError,
            r"unknown ObjectChangeConfig option\(s\) \['marker'\]",
        ),
        ({"env_dynamics": {"light_intensity": (2, 1)}}, ValueError, "light_intensity"),
        ({"object_change": {"marker_modes": ("paint",)}}, ValueError, "marker_modes"),
        ({"colour": "red"}, TypeError, "colour"),
    ],
)
def test_bad_options_raise_clear_errors(kwargs, error, message):
    with pytest.raises(error, match=message):
        gym.make("vacm/ValveScrew-v0", **kwargs)


def test_bad_reset_options(make_env):
    env = make_env()
    with pytest.raises(ValueError, match="unknown scenario 'night'"):
        env.reset(seed=0, options={"scenario": "night"})
    with pytest.raises(
        ValueError,
        match=r"unknown reset option\(s\) \['speed'\]; valid: \['scenario', 'valve_start', "
        r"'scripted_episodes', 'scripted_noise'\]",
    ):
        env.reset(seed=0, options={"speed": 2})
    _, info = env.reset(seed=0, options={"scenario": "object_change"})
    assert info["scenario"] == "object_change"
    assert info["visual"]["marker_mode"] in ("recolor", "remove", "cover")


def play(env, steps, action=None):
    """Steps ``env`` ``steps`` times with ``action`` (zeros by default); the infos."""
    action = np.zeros(env.action_space.shape, np.float32) if action is None else action
    return [env.step(action)[4] for _ in range(steps)]


def test_scripted_episodes_play_the_gait_and_report_it(make_env):
    """scripted_episodes=1: the first episode after a seeded reset plays the gait whatever
    is sent, and says what it played; the autoreset after it and a seeded reset without the
    option play what they are sent."""
    env = make_env(episode_steps=80)
    options = {"scripted_episodes": 1}
    env.reset(seed=4, options=options)
    infos = play(env, 80)
    executed = np.array([info["executed_action"] for info in infos])
    assert executed.shape == (80, 6) and executed.dtype == np.float32
    assert np.all((executed >= 0) & (executed <= 1))
    assert np.abs(executed).sum() > 10  # not the zeros sent
    assert infos[-1]["valve_angle"] > 4.0  # the gait's turn, past every learnt stop
    # With noise: seeded, the same reset plays the same noise, another seed other noise.
    noisy = {"scripted_episodes": 1, "scripted_noise": 0.1}
    played = []
    for seed in (4, 4, 5):
        env.reset(seed=seed, options=noisy)
        played.append(np.array([info["executed_action"] for info in play(env, 80)]))
    np.testing.assert_array_equal(played[0], played[1])
    assert not np.array_equal(played[0], played[2])
    assert not np.array_equal(played[0], executed)
    # The worker's autoreset: unseeded, the same options, the count used up.
    env.reset(options=options)
    assert not env.unwrapped.scripted
    later = play(env, 80)
    assert all("executed_action" not in info for info in later)
    assert abs(later[-1]["valve_angle"]) < 0.5  # zeros do not turn it
    # An evaluation's seeded reset, without the option, cancels the episodes still owed,
    # and the autoresets after it play none.
    env.reset(seed=0, options={"scripted_episodes": 3})
    assert env.unwrapped.scripted
    env.reset(seed=1)
    assert not env.unwrapped.scripted
    env.reset(options={"scripted_episodes": 3})
    assert not env.unwrapped.scripted


def test_scripted_episodes_count_through_autoresets(make_env):
    env = make_env(episode_steps=2)
    options = {"scripted_episodes": 2}
    env.reset(seed=0, options=options)
    played = []
    for _ in range(3):
        played.append(env.unwrapped.scripted)
        play(env, 2)
        env.reset(options=options)
    assert played == [True, True, False]
    # Without noise (the default) the gait itself.
    env.reset(seed=0, options={"scripted_episodes": 1})
    first = play(env, 1)[0]["executed_action"]
    np.testing.assert_allclose(first, gait_action(env, 0), atol=1e-6)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"scripted_episodes": -1}, "scripted_episodes must be an integer >= 0, got -1"),
        ({"scripted_episodes": 1.5}, "scripted_episodes must be an integer >= 0, got 1.5"),
        ({"scripted_noise": "loud"}, "scripted_noise must be a number within 0-10, got 'loud'"),
    ],
)
def test_bad_scripted_options_are_named(make_env, options, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        make_env().reset(seed=0, options=options)


def test_random_valve_start_holds_for_its_reset_only(make_env):
    """valve_start="random" puts valve and target at one seeded angle in [-pi, pi), so the
    error starts at 0 as from the fixed start; the next plain reset starts fixed again."""
    env = make_env()
    angles = []
    for seed in (0, 1, 0):
        _, info = env.reset(seed=seed, options={"valve_start": "random"})
        assert -np.pi <= info["valve_angle"] < np.pi
        assert info["target_angle"] == pytest.approx(info["valve_angle"])
        assert info["target_error"] == pytest.approx(0.0, abs=1e-9)
        angles.append(info["valve_angle"])
    assert angles[0] == angles[2] != angles[1]
    assert abs(angles[0]) > 1e-3
    _, info = env.reset(seed=0)
    assert info["valve_angle"] == 0.0 and info["target_angle"] == 0.0
    # The target runs on from where it started, at the usual pace.
    env.reset(seed=1, options={"valve_start": "random"})
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert info["target_angle"] == pytest.approx(angles[1] + 0.05)
    with pytest.raises(ValueError, match="unknown valve_start 'spin'"):
        env.reset(seed=0, options={"valve_start": "spin"})


def test_valve_start_option_sets_every_resets_start(make_env):
    """valve_start="random" at make time starts every episode at an angle of its own; a
    reset's own option still wins."""
    env = make_env(valve_start="random")
    starts = {env.reset(seed=seed)[1]["valve_angle"] for seed in range(4)}
    assert len(starts) == 4 and 0.0 not in starts
    _, info = env.reset(seed=0, options={"valve_start": "fixed"})
    assert info["valve_angle"] == 0.0
    with pytest.raises(ValueError, match="unknown valve_start 'spin'"):
        make_env(valve_start="spin")


def test_random_valve_start_keeps_the_visual_changes(make_env):
    """The angle is drawn after the episode's visual changes: a seed draws the same ones
    from either start."""
    env = make_env(scenario="object_change")
    _, fixed = env.reset(seed=3)
    _, random = env.reset(seed=3, options={"valve_start": "random"})
    assert fixed["visual"] == random["visual"]


@pytest.mark.parametrize("action_mode", ["paper", "robel"])
def test_reference_policies_score_as_measured(make_env, action_mode):
    """Physics regression: the zero action never moves the valve; the scripted gait turns
    it at about the target's pace in either action mode (docs/design.md: 0.418 and 0.890)."""
    env = make_env(action_mode=action_mode)
    env.reset(seed=0)
    gait = [env.step(gait_action(env, t))[4]["success"] for t in range(EPISODE_STEPS)]
    assert np.mean(gait) >= 0.85
    paper = make_env()
    paper.reset(seed=0)
    rest = [paper.step(np.zeros(6))[4]["success"] for _ in range(EPISODE_STEPS)]
    assert np.mean(rest) == pytest.approx(0.4175, abs=0.002)
