"""Stable-Baselines3 on the env service, and a feature extractor for its 32 x 32 frames.

    from stable_baselines3 import PPO
    from envserver.sb3 import RemoteVecEnv, small_image_policy

    envs = RemoteVecEnv("127.0.0.1:50051")           # the K envs of one running worker
    model = PPO("MultiInputPolicy", envs, policy_kwargs=small_image_policy())
    model.learn(10_000)

SB3 wants its own ``VecEnv``, not a gymnasium vector env: :class:`RemoteVecEnv` adapts
:class:`envserver.remote.RemoteVectorEnv` (one Session, deadlines on every call). An env
whose episode ended is already reset in the returned observations, as SB3 expects; its
last observation is in ``infos[i]["terminal_observation"]`` and a time-limit end sets
``infos[i]["TimeLimit.truncated"]``. The worker's info scalars (``success``, ...) are in
``infos[i]``.

SB3's default image encoder (NatureCNN) needs frames of at least 36 x 36;
:class:`SmallImageExtractor` is a two-convolution encoder for the env's 32 x 32 frames,
concatenated with the joints, as the learner's own encoder is.

Stable-Baselines3 is an optional dependency (``pip install stable-baselines3``;
``scripts/setup.sh`` installs it).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from envserver.remote import RemoteVectorEnv


class RemoteVecEnv(VecEnv):
    """The K envs of one env worker as an SB3 ``VecEnv``."""

    def __init__(self, address: str, timeout: float = 60.0) -> None:
        self.remote = RemoteVectorEnv(address, timeout)
        self.render_mode = None
        super().__init__(
            self.remote.num_envs,
            self.remote.single_observation_space,
            self.remote.single_action_space,
        )
        self._actions: np.ndarray | None = None

    def reset(self):
        seeds = list(self._seeds)
        options = self._options[0] if self._options else {}
        observations, _ = self.remote.reset(
            seed=seeds if any(s is not None for s in seeds) else None, options=options or None
        )
        self._reset_seeds()
        self._reset_options()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        observations, rewards, terminated, truncated, infos = self.remote.step(self._actions)
        dones = terminated | truncated
        final_info = infos.get("final_info", {})
        per_env: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info = {
                key: values[i]
                for key, values in infos.items()
                if not key.startswith("_")
                and isinstance(values, np.ndarray)
                and values.dtype != object
                and infos.get(f"_{key}", np.ones(self.num_envs, bool))[i]
            }
            if dones[i]:
                info["terminal_observation"] = infos["final_obs"][i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                for key, values in final_info.items():
                    if not key.startswith("_") and final_info[f"_{key}"][i]:
                        info[key] = values[i]
            per_env.append(info)
        return observations, rewards.astype(np.float32), dones, per_env

    def close(self) -> None:
        self.remote.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        count = len(list(self._get_indices(indices)))
        if attr_name == "render_mode":
            return [None] * count
        if hasattr(self.remote, attr_name):
            return [getattr(self.remote, attr_name)] * count
        raise AttributeError(
            f"{attr_name!r}: the envs live in the worker at {self.remote.address}; only "
            "the worker's spec is known here"
        )

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(
            f"cannot set {attr_name!r} on envs that live in the worker at {self.remote.address}"
        )

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        raise AttributeError(
            f"cannot call {method_name!r} on envs that live in the worker at {self.remote.address}"
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class SmallImageExtractor(BaseFeaturesExtractor):
    """Two 3x3 stride-2 convolutions (16 and 32 channels) and a linear layer over the
    ``image`` (as SB3 hands it: channels first, scaled to [0, 1]), concatenated with every
    other entry of the observation flattened (the joints)."""

    def __init__(self, observation_space: gym.spaces.Dict, image_features: int = 64) -> None:
        image = observation_space["image"]
        channels, height, width = image.shape
        others = sum(
            int(np.prod(space.shape)) for key, space in observation_space.items() if key != "image"
        )
        super().__init__(observation_space, image_features + others)
        self.cnn = torch.nn.Sequential(
            torch.nn.Conv2d(channels, 16, 3, stride=2, padding=1),
            torch.nn.ReLU(),
            torch.nn.Conv2d(16, 32, 3, stride=2, padding=1),
            torch.nn.ReLU(),
            torch.nn.Flatten(),
        )
        with torch.no_grad():
            flat = self.cnn(torch.zeros(1, channels, height, width)).shape[1]
        self.head = torch.nn.Sequential(torch.nn.Linear(flat, image_features), torch.nn.ReLU())
        self.others = [key for key in observation_space.spaces if key != "image"]

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [self.head(self.cnn(observations["image"]))]
        parts += [observations[key].flatten(1) for key in self.others]
        return torch.cat(parts, dim=1)


def small_image_policy() -> dict[str, Any]:
    """``policy_kwargs`` for SB3's MultiInputPolicy on this project's envs: a fresh dict
    each call, since SB3's SAC writes ``use_sde`` into the one it is given (a shared dict
    would then break the next model, a PPO say)."""
    return {"features_extractor_class": SmallImageExtractor}
