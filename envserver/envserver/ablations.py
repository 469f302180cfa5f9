"""The visual-change families taken apart: one member on at a time, the rest at identity.

    python -m envserver.ablations            # NAME SCENARIO KEY=JSON, one line per member

Each member is a ``(scenario, env option)`` pair: the family's scenario with a config in
which every other member sits at its identity (see ``IDENTITY``), so a policy's score under
it is that member's damage alone. ``"none"`` (every member at identity) draws the base
scene exactly, frame for frame: the control. ``"all"`` is the family as Table I draws it.
``scripts/severity.sh`` scores kept runs on every member; ``python -m envserver.preview
--ablations`` draws them.

Floor colour and platform colour share one option (``color_strength``), so they are one
member here.
"""

from __future__ import annotations

import json
from typing import Any

# Each family with every member at identity: ROBEL's floor (white, its own texture, tiled
# 4 x 4 as basic_scene.xml has it), its lights and platform, the marker kept and the valve
# untouched.
IDENTITY: dict[str, dict[str, Any]] = {
    "env_dynamics": {
        "floor_texture_prob": 0.0,
        "floor_brightness": [1.0, 1.0],
        "texture_repeat": [4.0, 4.0],
        "color_strength": 0.0,
        "light_intensity": [1.0, 1.0],
        "light_direction_jitter": 0.0,
        "light_color_jitter": 0.0,
    },
    "object_change": {
        "marker_modes": ["keep"],
        "valve_recolor_prob": 0.0,
        "valve_texture_prob": 0.0,
    },
}

# family -> member -> the options that turn it on (the family's default values).
MEMBERS: dict[str, dict[str, dict[str, Any]]] = {
    "env_dynamics": {
        "none": {},
        "floor texture": {"floor_texture_prob": 0.8, "texture_repeat": [2.0, 12.0]},
        "floor brightness": {"floor_brightness": [0.3, 1.2]},
        "floor and platform colour": {"color_strength": 0.8},
        "light intensity": {"light_intensity": [0.4, 1.8]},
        "light direction": {"light_direction_jitter": 0.5},
        "light colour": {"light_color_jitter": 0.3},
        "all": None,
    },
    "object_change": {
        "none": {},
        "marker recolour": {"marker_modes": ["recolor"]},
        "marker removed": {"marker_modes": ["remove"]},
        "marker covered": {"marker_modes": ["cover"]},
        "valve recolour": {"valve_recolor_prob": 0.5},
        "valve texture": {"valve_texture_prob": 0.3},
        "all": None,
    },
}


def member_options(family: str, member: str) -> dict[str, Any] | None:
    """The family's config for one member on (``None``: the family's own defaults)."""
    try:
        on = MEMBERS[family][member]
    except KeyError:
        known = {f: list(m) for f, m in MEMBERS.items()}
        raise ValueError(f"unknown member {member!r} of {family!r}; known: {known}") from None
    return None if on is None else {**IDENTITY[family], **on}


def member_env_kwargs(family: str, member: str) -> dict[str, Any]:
    """``gymnasium.make`` options (beside ``scenario=family``) that draw one member."""
    options = member_options(family, member)
    return {} if options is None else {family: options}


def slug(member: str) -> str:
    """A file-name form of a member's name ("floor texture" -> "floor-texture")."""
    return member.replace(" ", "-")


def lines() -> list[str]:
    """``SLUG SCENARIO OPTION`` per member, OPTION as ``vacm eval --env-option`` takes it
    (``-`` for the family's defaults)."""
    out = []
    for family, members in MEMBERS.items():
        for member in members:
            options = member_options(family, member)
            option = "-"
            if options is not None:
                option = f"{family}={json.dumps(options, separators=(',', ':'))}"
            out.append(f"{family}-{slug(member)} {family} {option}")
    return out


if __name__ == "__main__":
    print("\n".join(lines()))
