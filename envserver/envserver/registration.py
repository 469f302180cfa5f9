"""Gymnasium ids of this package."""

import gymnasium as gym

VALVE_SCREW_ID = "vacm/ValveScrew-v0"
MOCK_ID = "vacm/Mock-v0"


def register_envs() -> None:
    """Registers the package's envs; idempotent. Also the ``gymnasium.envs`` entry point."""
    # Truncation at 80 steps is each env's own (``episode_steps``), so that options can
    # change it; no TimeLimit wrapper is added.
    if VALVE_SCREW_ID not in gym.registry:
        gym.register(id=VALVE_SCREW_ID, entry_point="envserver.valve_env:ValveScrewEnv")
    if MOCK_ID not in gym.registry:
        gym.register(id=MOCK_ID, entry_point="envserver.mock_env:MockEnv")
