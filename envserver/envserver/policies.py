"""Reference policies for the valve task: yardsticks for tests, previews and benchmarks."""

from __future__ import annotations

import numpy as np

GAIT_PERIOD = 12  # control steps per cycle
# Joint-target amplitudes (rad) of the open-loop gait, per finger: top, middle, bottom.
GAIT_AMPLITUDES = (0.48, 0.4, -0.5)


def gait_joint_targets(step: int) -> np.ndarray:
    """The open-loop scripted gait (docs/design.md): all fingers alike, a 12-step cycle.

    j0 = 0.48 sin(phi), j1 = 0.4 cos(phi), j2 = -0.5 cos(phi), phi = 2 pi step / 12.
    Turns the valve at about the target's pace (success rate ~0.89). The bottom joint moves
    as -1.25 x the middle one, paper mode's flexion synergy, so both action modes play it.
    """
    phi = 2 * np.pi * step / GAIT_PERIOD
    top, middle, bottom = GAIT_AMPLITUDES
    finger = np.array([top * np.sin(phi), middle * np.cos(phi), bottom * np.cos(phi)])
    return np.tile(finger, 3)


def gait_action(env, step: int) -> np.ndarray:
    """The gait as an action of ``env`` (a :class:`~envserver.valve_env.ValveScrewEnv` in
    either action mode), inverting the env's map from actions to joint targets."""
    return env.unwrapped.action_for_targets(gait_joint_targets(step))
