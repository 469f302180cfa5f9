"""Fig. 5 of the paper as an image: the scenarios over an episode (fig. 5 has the first three).

    python -m envserver.preview --out preview.png [--seed 0] [--steps 0,8,16,...]
    python -m envserver.preview --out members.png --ablations env_dynamics

Rows: Base, Object change, Environmental dynamics; each shows the frames at native 32x32
and upscaled (nearest neighbour), at the same steps of one seeded episode driven by the
scripted gait, so the valve turns. The same seed gives the same valve motion in every row:
only the look differs. With ``--ablations FAMILY``, one row per member of that family
alone (:mod:`envserver.ablations`) instead.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import envserver  # noqa: F401  (registers the env, picks the GL backend)
from envserver.ablations import MEMBERS, member_env_kwargs
from envserver.policies import gait_action
from envserver.registration import VALVE_SCREW_ID
from envserver.visual_changes import SCENARIOS

ROW_TITLES = {
    "base": "(a) Base",
    "object_change": "(b) Object change",
    "env_dynamics": "(c) Environmental dynamics",
    "unseen_textures": "(d) Unseen textures (not in the paper)",
}
SCALE = 4  # upscaling factor of the large frames
GAP = 6  # pixels between tiles
TITLE_HEIGHT = 22
BACKGROUND = 255


def episode_frames(scenario: str, seed: int, steps: list[int], image_size: int, **options) -> list:
    env = gym.make(
        VALVE_SCREW_ID, scenario=scenario, action_mode="robel", image_size=image_size, **options
    )
    try:
        observation, _ = env.reset(seed=seed)
        frames = {0: observation["image"]}
        for step in range(1, max(steps) + 1):
            observation, *_ = env.step(gait_action(env, step - 1))
            frames[step] = observation["image"]
        return [frames[s] for s in steps]
    finally:
        env.close()


def compose(rows: dict[str, list[np.ndarray]], steps: list[int]) -> np.ndarray:
    """Builds the RGB figure: per row (titled by its key), the native and upscaled strips."""
    size = next(iter(rows.values()))[0].shape[0]
    big = size * SCALE
    width = GAP + len(steps) * (big + GAP)
    blocks = []
    for scenario, frames in rows.items():
        title = np.full((TITLE_HEIGHT, width, 3), BACKGROUND, np.uint8)
        text = ROW_TITLES.get(scenario, scenario)
        cv2.putText(title, text, (GAP, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 0, 1)
        native = np.full((size + GAP, width, 3), BACKGROUND, np.uint8)
        upscaled = np.full((big + GAP, width, 3), BACKGROUND, np.uint8)
        for column, frame in enumerate(frames):
            left = GAP + column * (big + GAP)
            centre = left + (big - size) // 2
            native[:size, centre : centre + size] = frame
            upscaled[:big, left : left + big] = cv2.resize(
                frame, (big, big), interpolation=cv2.INTER_NEAREST
            )
        blocks += [title, native, upscaled]
    header = np.full((TITLE_HEIGHT, width, 3), BACKGROUND, np.uint8)
    for column, step in enumerate(steps):
        x = GAP + column * (big + GAP) + big // 2 - 20
        cv2.putText(header, f"t = {step}", (x, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 0, 1)
    return np.concatenate([header, *blocks], axis=0)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="PNG file to write")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (all rows)")
    parser.add_argument(
        "--steps", default="0,10,20,30,40,50,60,70", help="comma-separated steps to show"
    )
    parser.add_argument("--image-size", type=int, default=32, help="observation size (pixels)")
    parser.add_argument(
        "--ablations",
        choices=sorted(MEMBERS),
        help="instead: one row per member of this family alone (envserver.ablations)",
    )
    args = parser.parse_args(argv)
    try:
        steps = [int(s) for s in args.steps.split(",")]
    except ValueError:
        parser.error(f"--steps must be comma-separated integers, got {args.steps!r}")
    if not steps or min(steps) < 0 or max(steps) > 80:
        parser.error("--steps must lie within 0-80")
    if args.ablations:
        family = args.ablations
        rows = {}
        for member in MEMBERS[family]:
            kwargs = member_env_kwargs(family, member)
            title = f"{family}: {member}"
            rows[title] = episode_frames(family, args.seed, steps, args.image_size, **kwargs)
    else:
        rows = {s: episode_frames(s, args.seed, steps, args.image_size) for s in SCENARIOS}
    figure = compose(rows, steps)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), cv2.cvtColor(figure, cv2.COLOR_RGB2BGR)):
        raise SystemExit(f"could not write {args.out}")
    print(f"wrote {args.out} ({figure.shape[1]}x{figure.shape[0]})")


if __name__ == "__main__":
    main()
