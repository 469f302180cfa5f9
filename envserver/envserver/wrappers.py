"""What it takes to serve an env from pixels: rendering to an image observation, a frame
stack and an action repeat, as env options of ``serve`` (and of ``vacm train
--env-option``), so that a user gets DrQ's or the PlaNet benchmark's setting without writing
a server:

    python -m envserver serve --env Pendulum-v1 --port 0 \\
        --env-option pixels=84 --env-option frame_stack=3 --env-option action_repeat=4

Reserved env options (the service applies them and does not pass them to ``gym.make``):

- ``pixels``: ``N`` or ``[H, W]``. The observation becomes the env's ``render()`` frame
  (``render_mode="rgb_array"`` is asked for unless given), resized with area
  interpolation to H x W, uint8 RGB: a plain ``Box(0, 255, (H, W, 3), uint8)``.
- ``frame_stack``: ``k`` >= 1 (default 1). The last k images side by side in the channels,
  oldest first, ``(H, W, 3k)``; a reset repeats its first frame k times. Needs ``pixels``
  (or an env whose observation is already an (H, W, C) uint8 image).
- ``action_repeat``: ``n`` >= 1 (default 1). Each action is applied n times; the reward is
  their sum, the info the last one's, and the repeat stops early at an episode's end. A
  served step is then n of the env's own steps (the PlaNet benchmark counts the latter).

Any env a package registers is served by gymnasium's ``"module:EnvId"`` form of the id
(``--env my_package.envs:MyTask-v0`` imports ``my_package.envs`` first, which registers
it), so a user's own env needs no change here. DMC tasks come through ``shimmy``, in their
own venv (``scripts/setup_dmc.sh``): ``--env dm_control/cartpole-swingup-v0`` with
``pixels=84`` renders camera 0 at 84 x 84, as DrQ and the PlaNet benchmark do.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

WRAPPER_OPTIONS = ("pixels", "frame_stack", "action_repeat")


DMC_PREFIX = "dm_control/"


def make_env(env_id: str, env_kwargs: dict[str, Any]) -> gym.Env:
    """``gym.make(env_id, **kwargs)`` with the reserved options applied as wrappers."""
    kwargs = dict(env_kwargs)
    pixels = kwargs.pop("pixels", None)
    frame_stack = _positive(kwargs.pop("frame_stack", 1), "frame_stack")
    action_repeat = _positive(kwargs.pop("action_repeat", 1), "action_repeat")
    if pixels is not None:
        kwargs.setdefault("render_mode", "rgb_array")
    dmc = env_id.startswith(DMC_PREFIX)
    if dmc:
        _import_shimmy()
        if pixels is not None:
            # DrQ's and PlaNet's frames: camera 0 rendered at the frame size itself.
            height, width = _frame_size(pixels)
            kwargs.setdefault("render_kwargs", {"width": width, "height": height, "camera_id": 0})
    env = gym.make(env_id, **kwargs)
    if dmc:
        env = FoldSeed(env)
    if action_repeat > 1:
        env = ActionRepeat(env, action_repeat)
    if pixels is not None:
        env = PixelObservation(env, _frame_size(pixels))
    if frame_stack > 1:
        env = FrameStack(env, frame_stack)
    return env


def _import_shimmy() -> None:
    """shimmy registers the dm_control/ ids when imported (it declares no gymnasium entry
    point)."""
    try:
        import shimmy  # noqa: F401
    except ImportError as error:
        raise gym.error.Error(
            f"{DMC_PREFIX} envs need shimmy and dm-control ({error}): run scripts/setup_dmc.sh "
            "and serve them with .venv-dmc/bin/python (VACM_PYTHON for the learner's workers)"
        ) from None


def _positive(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return value


def _frame_size(pixels: Any) -> tuple[int, int]:
    if isinstance(pixels, int) and not isinstance(pixels, bool):
        pixels = [pixels, pixels]
    if (
        not isinstance(pixels, list | tuple)
        or len(pixels) != 2
        or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in pixels)
    ):
        raise ValueError(f"pixels must be N or [H, W] with positive integers, got {pixels!r}")
    return int(pixels[0]), int(pixels[1])


class FoldSeed(gym.Wrapper):
    """Reset seeds folded into [0, 2**32): dm_control (through shimmy) refuses any other,
    and the learner's are any int64. Seeds that differ by a multiple of 2**32 meet."""

    SEED_RANGE = 2**32

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            seed %= self.SEED_RANGE
        return self.env.reset(seed=seed, options=options)


class ActionRepeat(gym.Wrapper):
    """Applies each action ``repeat`` times: the rewards summed, the last info."""

    def __init__(self, env: gym.Env, repeat: int) -> None:
        super().__init__(env)
        self.repeat = repeat

    def step(self, action):
        total = 0.0
        for _ in range(self.repeat):
            observation, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return observation, total, terminated, truncated, info


class PixelObservation(gym.ObservationWrapper):
    """The env's rendered RGB frame, resized to (H, W), as the observation."""

    def __init__(self, env: gym.Env, size: tuple[int, int]) -> None:
        super().__init__(env)
        if env.render_mode != "rgb_array":
            raise ValueError(
                f"pixels needs render_mode='rgb_array'; the env has {env.render_mode!r}"
            )
        self.size = size
        self.observation_space = spaces.Box(0, 255, (*size, 3), np.uint8)

    def observation(self, observation):
        import cv2

        frame = np.asarray(self.env.render())
        if frame.ndim != 3 or frame.shape[2] < 3:
            raise ValueError(f"render() gave a frame of shape {frame.shape}, not (H, W, 3)")
        height, width = self.size
        resized = cv2.resize(
            np.ascontiguousarray(frame[..., :3]), (width, height), interpolation=cv2.INTER_AREA
        )
        return resized.astype(np.uint8)


class FrameStack(gym.ObservationWrapper):
    """The last ``k`` (H, W, C) uint8 images stacked in the channels, oldest first."""

    def __init__(self, env: gym.Env, k: int) -> None:
        super().__init__(env)
        space = env.observation_space
        if not (
            isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3
        ):
            raise ValueError(
                f"frame_stack stacks (H, W, C) uint8 images; the observation is {space} "
                "(add pixels=N to render one)"
            )
        self.k = k
        height, width, channels = space.shape
        self.observation_space = spaces.Box(0, 255, (height, width, channels * k), np.uint8)
        self._frames: deque[np.ndarray] = deque(maxlen=k)

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._frames.clear()
        for _ in range(self.k):
            self._frames.append(observation)
        return self._stacked(), info

    def observation(self, observation):
        self._frames.append(observation)
        return self._stacked()

    def _stacked(self) -> np.ndarray:
        return np.concatenate(list(self._frames), axis=2)
