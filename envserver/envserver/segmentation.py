"""Which part of the scene each pixel of an explained episode shows.

``vacm saliency`` writes, per step, the action it sent and a CRC-32C of the frame it saw
(``StepRecord.frame_crc32c``), with the env's id, its options and the reset seed.
:func:`replay_parts` plays that episode again in a fresh env and returns the env's part
segmentation of every frame. The env is deterministic given those (the same seed gives the
same frames), and each replayed frame is checked against the recorded CRC, so a replay that
drifted (another renderer, another env version) is an error rather than masks of other
frames. The part names are the env's (``metadata["segment_parts"]``, its
``part_segmentation()`` method); neither the learner nor this module names any part.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from envserver.wrappers import make_env


def _crc32c_table() -> np.ndarray:
    table = np.zeros(256, np.uint32)
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
        table[byte] = crc
    return table


_CRC32C = _crc32c_table().tolist()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli) of ``data``, as the Rust ``crc32c`` crate computes it."""
    crc = 0xFFFFFFFF
    table = _CRC32C
    for byte in data:
        crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]
    return crc ^ 0xFFFFFFFF


class ReplayError(RuntimeError):
    """The replayed episode is not the recorded one, or the env cannot segment."""


@dataclass(frozen=True)
class EpisodeParts:
    """Per step, the part index of every pixel: ``masks`` (T, H, W) uint8, indices into
    ``names``."""

    names: tuple[str, ...]
    masks: np.ndarray


def parse_options(options: Iterable[str]) -> dict[str, Any]:
    """gymnasium.make keyword arguments from KEY=VALUE strings, as the worker reads them."""
    from envserver.__main__ import parse_env_option

    return dict(parse_env_option(option) for option in options)


def _image(observation: Any) -> np.ndarray:
    if isinstance(observation, dict):
        images = [v for v in observation.values() if np.asarray(v).ndim == 3]
        if len(images) != 1:
            raise ReplayError(f"expected one image entry, got {len(images)}")
        return np.asarray(images[0])
    return np.asarray(observation)


def replay_parts(
    env_id: str,
    options: Sequence[str],
    scenario: str,
    seed: int,
    actions: Sequence[Sequence[float]],
    frame_crcs: Sequence[int],
) -> EpisodeParts:
    """Plays ``actions`` from ``reset(seed)`` in ``scenario`` and segments every observed
    frame (the frame before each action), checking each against ``frame_crcs``."""
    if len(actions) != len(frame_crcs):
        raise ReplayError(f"{len(actions)} actions but {len(frame_crcs)} frame checksums")
    env = make_env(env_id, parse_options(options))
    try:
        unwrapped = env.unwrapped
        names = tuple(unwrapped.metadata.get("segment_parts", ()))
        if not names or not hasattr(unwrapped, "part_segmentation"):
            raise ReplayError(f"{env_id} declares no segment_parts: it cannot be segmented")
        # The worker's probe reset, before the session's (EnvService does one at start).
        env.reset(seed=0)
        observation, _ = env.reset(seed=int(seed), options={"scenario": scenario})
        masks = []
        for step, (action, crc) in enumerate(zip(actions, frame_crcs, strict=True)):
            frame = np.ascontiguousarray(_image(observation))
            if crc32c(frame.tobytes()) != int(crc):
                raise ReplayError(
                    f"step {step}: the replayed frame differs from the recorded one "
                    f"({env_id}, scenario {scenario}, seed {seed})"
                )
            masks.append(np.asarray(unwrapped.part_segmentation(), np.uint8))
            observation, *_ = env.step(np.asarray(action, np.float32))
        return EpisodeParts(names, np.stack(masks))
    finally:
        env.close()
