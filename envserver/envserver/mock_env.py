"""``vacm/Mock-v0``: the valve env's spaces, no MuJoCo; for fast integration tests."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envserver.valve_env import (
    EPISODE_STEPS,
    RESET_POSE,
    check_scenario,
    check_steppable,
    clipped_action,
    reset_scenario,
)
from envserver.visual_changes import SCENARIOS, UNSEEN_TEXTURE_PATTERNS, texture_bank

IMAGE_SIZE = 32  # pixels per side
SQUARE = 6  # side of the drawn square, pixels
MARGIN = SQUARE // 2  # the square stays wholly inside the frame
BACKGROUND = 60  # grey level of the base background
JOINT_WAVE_PERIOD = 16  # steps; the joints are a clock, independent of the square
# Expected success of the best policy that ignores the image (a = 0.5: E|0.5 - p| = 1/4
# per coordinate), and of uniformly random actions (E max(0, 1 - |a0-p0| - |a1-p1|)).
BLIND_OPTIMUM = 0.5
RANDOM_SUCCESS = 11 / 30  # exact, for independent uniform a and p
OBSERVATIONS = ("dict", "image", "vector")
UNSEEN_BANK_SEED = 3  # as the valve env's unseen-textures bank
UNSEEN_BANK_SIZE = 4


@functools.cache
def _unseen_bank() -> list[np.ndarray]:
    """The mock's unseen textures, made once per process."""
    return texture_bank(UNSEEN_BANK_SEED, UNSEEN_BANK_SIZE, UNSEEN_TEXTURE_PATTERNS)


class MockEnv(gym.Env):
    """A contextual bandit with the valve env's spaces, that can only be solved from pixels.

    ## Action space
    ``Box(0, 1, (6,), float32)``, as the valve env's paper mode. Only the first two entries
    count; out-of-bounds actions are clipped; NaN, infinity or a wrong shape raise
    ``ValueError``.

    ## Observation space
    By ``observation`` (one mock per shape a learner must read):

    - ``"dict"`` (default): ``Dict(image=Box(0, 255, (32, 32, 3), uint8),
      joints=Box(-pi, pi, (9,), float32))``, the valve env's spaces. The image shows a white
      6x6 square on a grey background, at a position ``p`` in [0, 1]^2 drawn afresh every
      step. The joints are a clock (a sine of the step), which says nothing about ``p``.
    - ``"image"``: the image alone, a plain ``Box(0, 255, (32, 32, 3), uint8)``.
    - ``"vector"``: a plain ``Box(-1, 1, (4,), float32)``: ``2 p - 1`` (p scaled to
      [-1, 1]) and two clock entries; no image.

    Only the square (or ``p``) says where to point, so the blind optimum below holds for
    every shape.

    ## Rewards
    ``r = 1 - |a0 - px| - |a1 - py|``: 1 for an action that points at the square.
    ``info["success"] = max(0, r)``. A policy that ignores the image can do no better than
    a = 0.5: expected reward and success 0.5 (``BLIND_OPTIMUM``); a uniformly random one
    gets a reward of 1/3 and a success of 11/30 (``RANDOM_SUCCESS``); reading the square
    gives up to 1. A learner that scores clearly above 0.5 has read the pixels.

    ## Starting state / Episode end
    ``p`` drawn from the env's generator (seeded by ``reset(seed=...)``: deterministic).
    Never terminates; truncated after ``episode_steps`` (default 80).

    ## Arguments
    - ``scenario``: ``"base"`` | ``"object_change"`` (the square's colour, per episode) |
      ``"env_dynamics"`` (the background's colour, per step) | ``"unseen_textures"`` (a
      background texture of the valve env's unseen patterns, per episode). They never
      change ``p``.
    - ``observation``: ``"dict"`` | ``"image"`` | ``"vector"`` (see Observation space).
    - ``episode_steps``: steps before truncation.
    - ``step_delay``: seconds each step sleeps (to test slow workers); default 0.
    - ``fail_at_step``: step number at which ``step`` raises ``RuntimeError`` (to test env
      failures); default never.
    - ``training_reset_options``: a dict this env declares as its training resets' options
      (``metadata["training_reset_options"]``, to test a learner's use of them); default
      none.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "scenarios": SCENARIOS}

    def __init__(
        self,
        scenario: str = "base",
        episode_steps: int = EPISODE_STEPS,
        step_delay: float = 0.0,
        fail_at_step: int | None = None,
        render_mode: str | None = None,
        observation: str = "dict",
        training_reset_options: dict[str, Any] | None = None,
    ) -> None:
        check_scenario(scenario)
        if training_reset_options:
            # The instance's own metadata: the class's stays as declared.
            self.metadata = {**self.metadata, "training_reset_options": training_reset_options}
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {OBSERVATIONS}")
        if int(episode_steps) < 1:
            raise ValueError(f"episode_steps must be >= 1, got {episode_steps!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or 'rgb_array'")
        self.scenario = scenario
        self.episode_steps = int(episode_steps)
        self.step_delay = float(step_delay)
        self.fail_at_step = fail_at_step
        self.render_mode = render_mode
        self.observation = observation
        image_space = spaces.Box(0, 255, (IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
        self.observation_space = {
            "dict": spaces.Dict(
                image=image_space, joints=spaces.Box(-np.pi, np.pi, (9,), np.float32)
            ),
            "image": image_space,
            "vector": spaces.Box(-1.0, 1.0, (4,), np.float32),
        }[observation]
        self.action_space = spaces.Box(0.0, 1.0, (6,), np.float32)
        self._steps: int | None = None
        self._square_rgb = np.full(3, 255, np.uint8)
        self._background: np.ndarray | None = None  # a texture, in unseen_textures
        self._position = np.zeros(2)
        self._frame = None

    def _draw(self):
        if self.scenario == "env_dynamics":
            background = self.np_random.integers(0, 256, 3).astype(np.uint8)
        else:
            background = np.full(3, BACKGROUND, np.uint8)
        image = np.empty((IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
        image[:] = background if self._background is None else self._background
        span = IMAGE_SIZE - 2 * MARGIN - SQUARE
        col, row = (MARGIN + np.round(self._position * span)).astype(int)
        image[row : row + SQUARE, col : col + SQUARE] = self._square_rgb
        self._frame = image
        phase = 2 * np.pi * self._steps / JOINT_WAVE_PERIOD
        if self.observation == "image":
            return image.copy()
        if self.observation == "vector":
            clock = [np.sin(phase), np.cos(phase)]
            return np.concatenate([2 * self._position - 1, clock]).astype(np.float32)
        joints = (RESET_POSE + 0.3 * np.sin(phase + np.arange(9))).astype(np.float32)
        return {"image": image.copy(), "joints": joints}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.scenario = reset_scenario(options, self.scenario)
        self._steps = 0
        self._square_rgb = np.full(3, 255, np.uint8)
        if self.scenario == "object_change":
            self._square_rgb = self.np_random.integers(128, 256, 3).astype(np.uint8)
        self._background = None
        if self.scenario == "unseen_textures":
            bank = _unseen_bank()
            texture = bank[self.np_random.integers(len(bank))]
            self._background = texture[:IMAGE_SIZE, :IMAGE_SIZE]
        self._position = self.np_random.uniform(0, 1, 2)
        return self._draw(), {"success": 1.0, "step": 0, "scenario": self.scenario}

    def step(self, action):
        check_steppable(self._steps, self.episode_steps)
        action = clipped_action(action, self.action_space)
        if self.step_delay > 0:
            import time

            time.sleep(self.step_delay)
        self._steps += 1
        if self.fail_at_step is not None and self._steps == int(self.fail_at_step):
            raise RuntimeError(f"mock failure injected at step {self._steps}")
        error = float(np.abs(action[:2] - self._position).sum())
        reward = 1.0 - error
        self._position = self.np_random.uniform(0, 1, 2)
        observation = self._draw()
        truncated = self._steps >= self.episode_steps
        info = {"success": max(0.0, reward), "step": self._steps, "scenario": self.scenario}
        return observation, reward, False, truncated, info

    def render(self):
        return None if self._frame is None else self._frame.copy()
