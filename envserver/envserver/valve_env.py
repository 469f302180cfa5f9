"""The paper's valve-rotation task (section IV-A): ROBEL's DClawScrewFixed-v0 from pixels."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envserver import assets, lod
from envserver.info_keys import EXECUTED_ACTION
from envserver.policies import gait_joint_targets
from envserver.render import QUALITIES as RENDER_QUALITIES
from envserver.render import FrameRenderer
from envserver.visual_changes import (
    MARKER_COVER,
    MARKER_SITE,
    SCENARIOS,
    EnvDynamicsConfig,
    ObjectChangeConfig,
    UnseenTexturesConfig,
    VisualChanges,
    augment_spec,
    make_config,
)

# Physics (ROBEL's DClawScrewFixed-v0).
TIMESTEP = 0.0025  # s, MuJoCo step of ROBEL's model
FRAME_SKIP = 40  # physics steps per control step
CONTROL_DT = TIMESTEP * FRAME_SKIP  # s, 0.1
EPISODE_STEPS = 80  # control steps per episode (T)
TARGET_VELOCITY = 0.5  # rad/s the target advances, unbounded
RESET_POSE = np.array([0.0, -np.pi / 3, np.pi / 3] * 3)  # rad, per finger: top, middle, bottom
# The D'Claw group's qpos_range in ROBEL (robel 0.1.2, robel/dclaw/base_env.py,
# BaseDClawEnv._configure_robot): the bounds on the claw's joint targets (rad), and, since
# the group runs in joint-position control, also the range ROBEL denormalises its [-1, 1]
# action onto (robel/components/robot/group_config.py: actuator_range defaults to
# qpos_range), not the position actuators' wider ctrlrange.
JOINT_RANGES = np.array([(-0.48, 0.48), (-np.pi / 3, np.pi / 3), (-np.pi / 2, np.pi / 2)] * 3)
JOINT_CENTRES = JOINT_RANGES.mean(axis=1)
JOINT_HALF_RANGES = (JOINT_RANGES[:, 1] - JOINT_RANGES[:, 0]) / 2
# Paper mode's flexion synergy: one flexion value drives a finger's middle joint over its
# range and the bottom joint by bottom = FLEXION_SYNERGY x middle (rad/rad). The scripted
# gait (envserver.policies) moves the two joints this way, so it is expressible; the bottom
# joint then spans +-1.25 pi/3 = +-1.31 rad, inside its +-pi/2 range.
FLEXION_SYNERGY = -1.25
MAX_JOINT_SPEED = 2 * np.pi / 3  # rad/s, ROBEL's qvel_range
NUM_CLAW_JOINTS = 9
JOINTS_PER_FINGER = 3
VALVE_JOINT = "valve_OBJRx"
TARGET_BODY = "target"
# Where a reset puts the valve (and the target with it): "fixed" at 0 rad, as the paper
# and ROBEL's DClawScrewFixed do, or "random", uniform in [-pi, pi) rad from the env's
# generator, as ROBEL's DClawScrewRandom does (a training distribution; the task is
# scored from the fixed start).
VALVE_STARTS = ("fixed", "random")
CAMERA = "object_target"
# Reward, eq. (5): r = -5|d| + 10 I(|d| < 0.25) + 50 I(|d| < 0.1).
DISTANCE_COST = 5.0
NEAR_BONUS, NEAR_THRESHOLD = 10.0, 0.25  # reward, rad
CLOSE_BONUS, CLOSE_THRESHOLD = 50.0, 0.10  # reward, rad
# ROBEL's extra costs (robel/dclaw/turn.py), off by default.
POSE_COST = 1.0
VELOCITY_COST = 1.0
VELOCITY_COST_THRESHOLD = 0.5  # rad/s

ACTION_MODES = ("paper", "robel")
PAPER_ACTION_DIM = 2 * 3  # per finger: abduction, flexion


# The privileged state an asymmetric critic reads (Spec.critic_info_keys), in its order:
# the wrapped error, both angles as (cos, sin) so that a full turn is continuous, and the
# valve's angle modulo its 3-fold symmetry (cos 3x, sin 3x), which is what an image can tell.
CRITIC_INFO_KEYS = (
    "target_error",
    "valve_angle_cos",
    "valve_angle_sin",
    "target_angle_cos",
    "target_angle_sin",
    "valve_angle_cos3",
    "valve_angle_sin3",
)


# The scene's parts, as saliency is measured on them (``metadata["segment_parts"]``):
# ``part_segmentation()`` gives, per pixel of the observation, the index of the part drawn
# there, 0 ("background") where nothing is. A geom or site takes its body's part (ROBEL's
# collision copies, "_FFL12", their original's) unless it is named below.
SEGMENT_PARTS = (
    "background",
    "floor",
    "claw_base",
    "fingers",
    "fingertips",
    "valve_base",
    "valve",
    "marker",
    "target",
)
PART_OF_BODY = {
    "world": "floor",
    "mount": "claw_base",
    "dclaw": "claw_base",
    "ffbase": "claw_base",
    "mfbase": "claw_base",
    "thbase": "claw_base",
    "ff10": "fingers",
    "ffl11": "fingers",
    "mf20": "fingers",
    "mfl21": "fingers",
    "th30": "fingers",
    "thl31": "fingers",
    "ffl12": "fingertips",
    "mfl22": "fingertips",
    "thl32": "fingertips",
    "object": "valve_base",
    "valve_base": "valve_base",
    "valve": "valve",
    "target": "target",
}
PART_OF_NAMED = {MARKER_SITE: "marker", MARKER_COVER: "marker"}


def privileged_state(valve: float, target: float, error: float) -> dict[str, float]:
    """The info scalars of ``CRITIC_INFO_KEYS`` for the valve and target angles (rad)."""
    return {
        "target_error": float(error),
        "valve_angle_cos": float(np.cos(valve)),
        "valve_angle_sin": float(np.sin(valve)),
        "target_angle_cos": float(np.cos(target)),
        "target_angle_sin": float(np.sin(target)),
        "valve_angle_cos3": float(np.cos(3 * valve)),
        "valve_angle_sin3": float(np.sin(3 * valve)),
    }


def wrap_angle(angle):
    """Maps an angle (rad) to [-pi, pi)."""
    return np.mod(np.asarray(angle) + np.pi, 2 * np.pi) - np.pi


def task_reward(target_error: float) -> float:
    """Eq. (5) of the paper for the wrapped error ``target - valve`` (rad)."""
    distance = abs(float(target_error))
    return (
        -DISTANCE_COST * distance
        + NEAR_BONUS * (distance < NEAR_THRESHOLD)
        + CLOSE_BONUS * (distance < CLOSE_THRESHOLD)
    )


def success_rate(target_error: float) -> float:
    """Eq. (6): the step's success rate, 1 - |d| / pi for the wrapped error d."""
    return 1.0 - abs(float(target_error)) / np.pi


def clipped_action(action: Any, space: spaces.Box, context: str = "") -> np.ndarray:
    """``action`` as float64, clipped to ``space``; ValueError naming a wrong shape, a
    non-numeric value, NaN or infinity."""
    try:
        array = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action must be numeric, got {action!r}: {error}") from None
    if array.shape != space.shape:
        note = f" ({context})" if context else ""
        raise ValueError(f"action has shape {array.shape}, expected {space.shape}{note}")
    bad = ~np.isfinite(array)
    if bad.any():
        raise ValueError(
            f"action contains NaN or infinite values at indices {np.flatnonzero(bad).tolist()}"
        )
    return np.clip(array, space.low, space.high)


def check_scenario(scenario: str) -> str:
    """``scenario`` if it is one of SCENARIOS; ValueError naming it otherwise."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; expected one of {SCENARIOS}")
    return scenario


def check_steppable(steps: int | None, episode_steps: int) -> None:
    """RuntimeError for a step before the first reset or after the episode ended."""
    if steps is None:
        raise RuntimeError("step() called before reset(): call reset() first")
    if steps >= episode_steps:
        raise RuntimeError(f"the episode ended after {episode_steps} steps: call reset() first")


def reset_scenario(
    options: dict[str, Any] | None, current: str, also_valid: tuple[str, ...] = ()
) -> str:
    """The scenario a reset asks for (``options={"scenario": ...}``), else ``current``;
    ValueError naming an unknown scenario or any option other than ``scenario`` and
    ``also_valid`` (the env's own, read by its caller)."""
    options = {key: value for key, value in dict(options or {}).items() if key not in also_valid}
    scenario = options.pop("scenario", None)
    if options:
        valid = ["scenario", *also_valid]
        raise ValueError(f"unknown reset option(s) {sorted(options)}; valid: {valid}")
    return current if scenario is None else check_scenario(scenario)


# Reset options of the scripted behaviour (see the env's docstring, "Scripted episodes").
SCRIPTED_OPTIONS = ("scripted_episodes", "scripted_noise")
# Std of the gait's action noise, in half-ranges of the action. 0: the gait is fragile, and
# even 0.01 stops it at 2.1-2.3 rad (a third of a turn) in 5 of 12 seeds, 0.02 in 8 of 12;
# noiseless it turns the valve 4.18 rad in 80 steps.
DEFAULT_SCRIPTED_NOISE = 0.0


def scripted_options(options: dict[str, Any] | None) -> tuple[int, float]:
    """``(scripted_episodes, scripted_noise)`` of a reset's options, ValueError naming a bad
    one."""
    options = dict(options or {})
    episodes, noise = options.get("scripted_episodes", 0), options.get("scripted_noise")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 0:
        raise ValueError(f"scripted_episodes must be an integer >= 0, got {episodes!r}")
    noise = DEFAULT_SCRIPTED_NOISE if noise is None else noise
    if isinstance(noise, bool) or not isinstance(noise, int | float) or not 0 <= noise <= 10:
        raise ValueError(f"scripted_noise must be a number within 0-10, got {noise!r}")
    return episodes, float(noise)


def check_valve_start(start: str) -> str:
    """``start`` if it is one of ``VALVE_STARTS``, else ValueError naming it."""
    if start not in VALVE_STARTS:
        raise ValueError(f"unknown valve_start {start!r}; expected one of {VALVE_STARTS}")
    return start


def paper_joint_targets(action: np.ndarray) -> np.ndarray:
    """Paper mode's map: six values in [0, 1], per finger (abduction, flexion), to the nine
    joint targets (rad), per finger (top, middle, bottom)."""
    per_finger = np.asarray(action, dtype=np.float64).reshape(3, 2)
    low, high = JOINT_RANGES[:JOINTS_PER_FINGER, 0], JOINT_RANGES[:JOINTS_PER_FINGER, 1]
    top = low[0] + per_finger[:, 0] * (high[0] - low[0])
    middle = low[1] + per_finger[:, 1] * (high[1] - low[1])
    return np.stack([top, middle, FLEXION_SYNERGY * middle], axis=1).reshape(NUM_CLAW_JOINTS)


def paper_action_for_targets(targets: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    """Inverse of :func:`paper_joint_targets` (unclipped); ValueError naming the finger whose
    bottom target is not ``FLEXION_SYNERGY`` x its middle target."""
    per_finger = np.asarray(targets, dtype=np.float64).reshape(3, JOINTS_PER_FINGER)
    off = np.abs(per_finger[:, 2] - FLEXION_SYNERGY * per_finger[:, 1]) > tolerance
    if off.any():
        raise ValueError(
            f"paper mode cannot express these targets: finger(s) {np.flatnonzero(off).tolist()} "
            f"have bottom != {FLEXION_SYNERGY} x middle"
        )
    low, high = JOINT_RANGES[:2, 0], JOINT_RANGES[:2, 1]
    return ((per_finger[:, :2] - low) / (high - low)).reshape(PAPER_ACTION_DIM)


class ValveScrewEnv(gym.Env):
    """Turn ROBEL's 3-spoke valve with the D'Claw so that it follows a target moving at 0.5 rad/s.

    The paper's task (section IV-A, ROBEL's ``DClawScrewFixed-v0``) with a 32x32 top-down
    image instead of the valve's angle. ROBEL's own assets are loaded with the current
    ``mujoco`` bindings; physics, joint-target bounds and reward follow ROBEL.

    ## Action space

    ``action_mode="paper"`` (default): ``Box(0, 1, (6,), float32)``, the paper's du = 6: per
    finger an abduction value ``a`` and a flexion value ``f``, in the order finger 1 (a, f),
    finger 2, finger 3. ``a`` maps linearly onto the top joint's range (0: -0.48, 1: +0.48
    rad); ``f`` maps linearly onto the middle joint's range (0: -pi/3, 1: +pi/3) and drives
    the bottom joint by the synergy ``bottom = -1.25 x middle`` (``FLEXION_SYNERGY``), the
    coupling of the scripted gait, which this mode therefore expresses exactly.

    ``action_mode="robel"``: ``Box(-1, 1, (9,), float32)``, ROBEL's action: all nine joint
    targets, denormalised from [-1, 1] onto the D'Claw group's ``qpos_range`` as ROBEL's
    joint-position control does (``target = centre + action x half_range``).

    Either way the nine targets are then bounded as ROBEL's ``RobotComponent`` does: clipped to
    the joint ranges ``[(-0.48, 0.48), (-pi/3, pi/3), (-pi/2, pi/2)]`` per finger, then limited
    to move at most ``2 pi/3 rad/s x 0.1 s`` from the current joint positions.
    ``action_for_targets`` inverts the map (the scripted gait uses it).

    Actions outside the space are clipped to it (not an error). An action of the wrong
    shape, or containing NaN or infinity, raises ``ValueError``.

    ## Observation space

    ``Dict(image=Box(0, 255, (H, W, 3), uint8), joints=Box(-pi, pi, (9,), float32))``:
    the RGB frame of camera ``camera`` (default the top-down ``object_target``, H = W = 32)
    and the claw's nine joint positions (rad), finger by finger, top joint first. The valve's
    angle is *not* observed: it must be read from the image.

    ## Rewards

    Eq. (5) of the paper, with ``d = wrap(target - valve)`` in [-pi, pi):
    ``r = -5|d| + 10 I(|d| < 0.25) + 50 I(|d| < 0.1)``, from -5 pi to +60 per step.
    ``robel_costs=True`` adds ROBEL's ``-||q - q_reset||`` and
    ``-||qdot[|qdot| >= 0.5]||`` costs on the claw.

    ``info["success"]`` is eq. (6), ``1 - |d| / pi``; an episode's success rate is its
    mean over the 80 steps (eqs. 6-8).

    ## Starting state

    Claw at ``[0, -pi/3, pi/3]`` per finger, at rest; valve at 0; target at 0. Deterministic:
    the seed only drives the visual changes. With ``valve_start="random"`` valve and target
    start at one angle drawn uniformly from [-pi, pi) by the seeded generator, as ROBEL's
    ``DClawScrewRandom`` does; ``reset(options={"valve_start": ...})`` overrides it for that
    reset only.

    ## Scripted episodes

    ``reset(seed=..., options={"scripted_episodes": K})`` makes this env's next K episodes
    (this one and the K - 1 unseeded resets after it, a worker's autoresets) play the
    open-loop gait of docs/design.md (:func:`envserver.policies.gait_joint_targets`) in
    place of the actions sent, with Gaussian noise of ``scripted_noise`` half-ranges of the
    action per dimension (default 0: the gait itself, which turns the valve 4.18 rad in 80
    steps; even 0.02 stops it below 2.5 rad in 8 of 12 seeds), clipped to the action space,
    from a generator seeded by the reset's seed. Every step of such an episode reports the
    action it executed as ``info["executed_action"]`` (``info_keys.EXECUTED_ACTION``;
    float32, the action's shape), which the service sends as
    ``StepResult.executed_actions``, so that a learner's replay holds what was played. A
    seeded reset without the option plays none: an evaluation's resets never carry it. It
    puts episodes that turn the valve past where early policies stop into a learner's replay
    (docs/decisions.md); the scene, rewards and frames are those of any episode.
    ``metadata["training_reset_options"]`` asks a learner for ``scripted_episodes=1`` on its
    training resets (``Spec.training_reset_options_json``).

    ## Episode end

    The task never terminates (``terminated`` is always False). The episode is truncated
    after ``episode_steps`` (default 80) steps, 8 s of simulated time. Stepping a finished
    episode, or stepping before the first reset, raises ``RuntimeError``.

    ## Info

    Every ``reset`` and ``step``: ``success`` (the step's success rate), ``valve_angle``,
    ``target_angle`` (unbounded, rad), ``target_error`` (wrapped, rad), the privileged
    state's derived scalars (``CRITIC_INFO_KEYS``: cos and sin of both angles, and of three
    times the valve's), ``step``, ``scenario`` and ``visual``, the visual-change parameters
    drawn for this frame. ``metadata["critic_info_keys"]`` declares the privileged state to
    the service (``Spec.critic_info_keys``).

    ## Parts

    ``metadata["segment_parts"]`` names the scene's parts (``SEGMENT_PARTS``: floor, claw
    base, fingers, fingertips, valve base, valve, marker, target, and the background), and
    ``part_segmentation()`` says which one each pixel of the last observation shows, for
    measuring where a policy looks (``envserver.segmentation``).

    ## Arguments

    - ``scenario``: ``"base"`` | ``"object_change"`` | ``"env_dynamics"`` |
      ``"unseen_textures"`` (see :mod:`envserver.visual_changes`);
      ``reset(options={"scenario": ...})`` switches it.
    - ``object_change``, ``env_dynamics``, ``unseen_textures``: dicts of the families'
      fields (:class:`~envserver.visual_changes.ObjectChangeConfig`,
      :class:`~envserver.visual_changes.EnvDynamicsConfig`,
      :class:`~envserver.visual_changes.UnseenTexturesConfig`) for harder or other variants.
    - ``action_mode``: ``"paper"`` | ``"robel"``.
    - ``valve_start``: ``"fixed"`` (the paper's) | ``"random"`` (see Starting state).
    - ``image_size``: an int, or ``(height, width)``; ``camera``: any camera of the model.
    - ``render_quality``: ``"fast"`` (default) | ``"design"`` | ``"full"`` (see
      :mod:`envserver.render`).
    - ``robel_costs``: add ROBEL's pose and velocity costs to the reward (default False).
    - ``episode_steps``: steps before truncation (default 80).
    - ``render_mode``: ``None`` or ``"rgb_array"`` (``render()`` returns the last frame).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": int(round(1 / CONTROL_DT)),
        "scenarios": SCENARIOS,
        "critic_info_keys": CRITIC_INFO_KEYS,
        "segment_parts": SEGMENT_PARTS,
        # What a learner's training resets carry unless it says otherwise: one scripted
        # episode an env after each (docs/decisions.md, `annealsel`).
        "training_reset_options": {"scripted_episodes": 1},
    }

    def __init__(
        self,
        scenario: str = "base",
        action_mode: str = "paper",
        valve_start: str = "fixed",
        image_size: int | tuple[int, int] = 32,
        camera: str = CAMERA,
        render_quality: str = "fast",
        robel_costs: bool = False,
        episode_steps: int = EPISODE_STEPS,
        object_change: dict[str, Any] | ObjectChangeConfig | None = None,
        env_dynamics: dict[str, Any] | EnvDynamicsConfig | None = None,
        unseen_textures: dict[str, Any] | UnseenTexturesConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        import mujoco

        self._mujoco = mujoco
        self.scenario = check_scenario(scenario)
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; expected one of {ACTION_MODES}")
        self.action_mode = action_mode
        self.valve_start = check_valve_start(valve_start)
        if isinstance(image_size, int | np.integer):
            height = width = int(image_size)
        else:
            height, width = (int(v) for v in image_size)
        if not (1 <= height <= 2048 and 1 <= width <= 2048):
            raise ValueError(f"image_size must be within 1-2048 pixels, got {image_size!r}")
        if render_quality not in RENDER_QUALITIES:
            raise ValueError(
                f"unknown render_quality {render_quality!r}; expected one of {RENDER_QUALITIES}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or 'rgb_array'")
        if int(episode_steps) < 1:
            raise ValueError(f"episode_steps must be >= 1, got {episode_steps!r}")
        self.render_mode = render_mode
        self.robel_costs = bool(robel_costs)
        self.episode_steps = int(episode_steps)
        object_cfg = make_config(ObjectChangeConfig, object_change)
        dynamics_cfg = make_config(EnvDynamicsConfig, env_dynamics)
        unseen_cfg = make_config(UnseenTexturesConfig, unseen_textures)

        scene = assets.valve_scene_path()
        spec = mujoco.MjSpec.from_file(str(scene))
        if render_quality == "fast":
            lod.use_simplified_visual_meshes(
                spec, scene, lod.DEFAULT_CELL, assets.cache_root() / "lod"
            )
        augment_spec(
            spec,
            dynamics_cfg.texture_bank_size,
            object_cfg.texture_bank_size,
            unseen_cfg.texture_bank_size,
        )
        self.model = spec.compile()
        if abs(self.model.opt.timestep - TIMESTEP) > 1e-12:
            raise RuntimeError(
                f"ROBEL's model has timestep {self.model.opt.timestep}, expected {TIMESTEP}"
            )
        self.data = mujoco.MjData(self.model)
        self._valve_qpos = self.model.jnt_qposadr[
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, VALVE_JOINT)
        ]
        self._target_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, TARGET_BODY)

        self.renderer = FrameRenderer(self.model, width, height, camera, render_quality)
        self.visuals = VisualChanges(
            self.model, self.renderer, object_cfg, dynamics_cfg, unseen_cfg
        )

        self.observation_space = spaces.Dict(
            image=spaces.Box(0, 255, (height, width, 3), np.uint8),
            joints=spaces.Box(-np.pi, np.pi, (NUM_CLAW_JOINTS,), np.float32),
        )
        if action_mode == "paper":
            self.action_space = spaces.Box(0.0, 1.0, (PAPER_ACTION_DIM,), np.float32)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (NUM_CLAW_JOINTS,), np.float32)
        self._steps: int | None = None  # None: not reset yet
        self._target_angle = 0.0
        self._frame: np.ndarray | None = None
        self._visual_params: dict[str, Any] = {}
        self._part_of_object: dict[int, np.ndarray] | None = None
        self._scripted_left = 0  # episodes still to play the gait, this one included
        self._scripted_noise = DEFAULT_SCRIPTED_NOISE
        self._scripted_rng = np.random.default_rng(0)

    # -- task ------------------------------------------------------------------------------

    def joint_targets(self, action: np.ndarray) -> np.ndarray:
        """Maps a (valid) action to the nine joint targets before ROBEL's bounds (rad)."""
        if self.action_mode == "robel":
            return JOINT_CENTRES + action * JOINT_HALF_RANGES
        return paper_joint_targets(action)

    def action_for_targets(self, targets: np.ndarray) -> np.ndarray:
        """The action whose joint targets are ``targets`` (nine, rad), clipped to the action
        space; ValueError where paper mode cannot express them (a bottom joint off the
        flexion synergy)."""
        targets = np.asarray(targets, dtype=np.float64)
        if targets.shape != (NUM_CLAW_JOINTS,):
            raise ValueError(f"targets have shape {targets.shape}, expected ({NUM_CLAW_JOINTS},)")
        if self.action_mode == "robel":
            action = (targets - JOINT_CENTRES) / JOINT_HALF_RANGES
        else:
            action = paper_action_for_targets(targets)
        return np.clip(action, self.action_space.low, self.action_space.high).astype(np.float32)

    def bounded_targets(self, targets: np.ndarray) -> np.ndarray:
        """ROBEL's ``_apply_action_bounds``: joint ranges, then the speed limit."""
        targets = np.clip(targets, JOINT_RANGES[:, 0], JOINT_RANGES[:, 1])
        current = self.data.qpos[:NUM_CLAW_JOINTS]
        speed = np.clip((targets - current) / CONTROL_DT, -MAX_JOINT_SPEED, MAX_JOINT_SPEED)
        return current + speed * CONTROL_DT

    def _set_target(self, angle: float) -> None:
        self._target_angle = float(angle)
        half = self._target_angle / 2
        self.model.body_quat[self._target_body] = (np.cos(half), 0.0, 0.0, np.sin(half))

    def physics_step(self, action: np.ndarray) -> None:
        """Advances the target and the simulation by one control step (no rendering)."""
        self.data.ctrl[:NUM_CLAW_JOINTS] = self.bounded_targets(self.joint_targets(action))
        self._set_target(self._target_angle + TARGET_VELOCITY * CONTROL_DT)
        self._mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)

    # -- gymnasium API ---------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.scenario = reset_scenario(
            options, self.scenario, also_valid=("valve_start", *SCRIPTED_OPTIONS)
        )
        start = check_valve_start(dict(options or {}).get("valve_start", self.valve_start))
        scripted_episodes, self._scripted_noise = scripted_options(options)
        if seed is not None:
            self._scripted_left = scripted_episodes
            # Its own stream: the visual changes draw the same with or without a script.
            self._scripted_rng = np.random.default_rng([seed, 0x5C])
        else:
            self._scripted_left = max(self._scripted_left - 1, 0)
        mujoco, data = self._mujoco, self.data
        mujoco.mj_resetData(self.model, data)
        self._visual_params = self.visuals.begin_episode(self.scenario, self.np_random)
        # Drawn after the visual changes, so a seed's first frames differ from the fixed
        # start's only by the angle.
        angle = 0.0 if start == "fixed" else float(self.np_random.uniform(-np.pi, np.pi))
        data.qpos[:NUM_CLAW_JOINTS] = RESET_POSE
        data.qpos[self._valve_qpos] = angle
        self._set_target(angle)
        mujoco.mj_forward(self.model, data)
        self._steps = 0
        return self._observe(), self._info()

    @property
    def scripted(self) -> bool:
        """Whether this episode plays the scripted gait (see "Scripted episodes")."""
        return self._scripted_left > 0

    def step(self, action):
        check_steppable(self._steps, self.episode_steps)
        action = clipped_action(action, self.action_space, f"action_mode={self.action_mode!r}")
        if self.scripted:
            action = self._scripted_action()
        self.physics_step(action)
        self._steps += 1
        self._visual_params = self.visuals.on_step(self.scenario, self._steps, self.np_random)
        observation = self._observe()
        error = self.target_error
        reward = task_reward(error)
        if self.robel_costs:
            claw_qvel = self.data.qvel[:NUM_CLAW_JOINTS]
            reward -= POSE_COST * np.linalg.norm(self.data.qpos[:NUM_CLAW_JOINTS] - RESET_POSE)
            fast = claw_qvel[np.abs(claw_qvel) >= VELOCITY_COST_THRESHOLD]
            reward -= VELOCITY_COST * np.linalg.norm(fast)
        truncated = self._steps >= self.episode_steps
        info = self._info()
        if self.scripted:
            info[EXECUTED_ACTION] = action.astype(np.float32)
        return observation, float(reward), False, truncated, info

    def _scripted_action(self) -> np.ndarray:
        """The gait's action at this step, with the scripted noise, in the action space."""
        gait = self.action_for_targets(gait_joint_targets(self._steps)).astype(np.float64)
        low, high = self.action_space.low, self.action_space.high
        noise = self._scripted_rng.normal(0.0, self._scripted_noise, gait.shape)
        return np.clip(gait + noise * (high - low) / 2, low, high)

    def render(self):
        return None if self._frame is None else self._frame.copy()

    def close(self) -> None:
        renderer = getattr(self, "renderer", None)
        if renderer is not None:
            renderer.close()

    # -- observation -----------------------------------------------------------------------

    @property
    def valve_angle(self) -> float:
        return float(self.data.qpos[self._valve_qpos])

    @property
    def target_error(self) -> float:
        return float(wrap_angle(self._target_angle - self.valve_angle))

    def part_segmentation(self) -> np.ndarray:
        """Per pixel of the last observation, the index in ``SEGMENT_PARTS`` of the part
        drawn there: (H, W) uint8, 0 where nothing is."""
        if self._frame is None:
            raise RuntimeError("part_segmentation before the first reset")
        if self._part_of_object is None:
            self._part_of_object = self._part_lookup()
        types, ids = self.renderer.segment(self.data)
        parts = np.zeros(types.shape, np.uint8)
        for kind, lookup in self._part_of_object.items():
            drawn = (types == kind) & (ids >= 0)
            parts[drawn] = lookup[ids[drawn]]
        return parts

    def _part_lookup(self) -> dict[int, np.ndarray]:
        """Part indices of every geom and site, by MuJoCo object type."""
        mujoco, model = self._mujoco, self.model
        index = {name: i for i, name in enumerate(SEGMENT_PARTS)}

        def part(kind, count, body_of):
            parts = np.zeros(count, np.uint8)
            for i in range(count):
                name = mujoco.mj_id2name(model, kind, i)
                body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_of[i])
                key = body.lstrip("_").lower()
                if name in PART_OF_NAMED:
                    parts[i] = index[PART_OF_NAMED[name]]
                elif key in PART_OF_BODY:
                    parts[i] = index[PART_OF_BODY[key]]
                else:
                    raise RuntimeError(f"body {body!r} of ROBEL's model has no part")
            return parts

        return {
            int(mujoco.mjtObj.mjOBJ_GEOM): part(
                mujoco.mjtObj.mjOBJ_GEOM, model.ngeom, model.geom_bodyid
            ),
            int(mujoco.mjtObj.mjOBJ_SITE): part(
                mujoco.mjtObj.mjOBJ_SITE, model.nsite, model.site_bodyid
            ),
        }

    def _observe(self) -> dict[str, np.ndarray]:
        # Positions (not dynamics) of the state mj_step left, with the new target pose and
        # lights: what the camera sees now. The next mj_step recomputes all of it.
        self._mujoco.mj_kinematics(self.model, self.data)
        self._mujoco.mj_camlight(self.model, self.data)
        self._frame = self.renderer.render(self.data)
        joints = self.data.qpos[:NUM_CLAW_JOINTS].astype(np.float32)
        return {"image": self._frame.copy(), "joints": joints}

    def _info(self) -> dict[str, Any]:
        error = self.target_error
        valve, target = self.valve_angle, self._target_angle
        return {
            "success": success_rate(error),
            "valve_angle": valve,
            "target_angle": target,
            "target_error": error,
            **privileged_state(valve, target, error),
            "step": self._steps,
            "scenario": self.scenario,
            "visual": self._visual_params,
        }
