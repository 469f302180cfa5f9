"""Saliency mass on the scene's parts, from explained episodes played again."""

import json

import envserver  # noqa: F401  (registers the env)
import gymnasium as gym
import numpy as np
import pytest
from envserver.registration import VALVE_SCREW_ID
from envserver.segmentation import crc32c
from envserver.valve_env import SEGMENT_PARTS

from vacm_analysis import cli, saliency_parts


def test_upsampling_is_bilinear_on_pixel_centres():
    grid = np.arange(16.0).reshape(4, 4)
    # Same size: the grid itself; a constant stays constant.
    np.testing.assert_allclose(saliency_parts.upsample_bilinear(grid, 4, 4), grid)
    np.testing.assert_allclose(saliency_parts.upsample_bilinear(np.ones((8, 8)), 32, 32), 1)
    # By 4, as the learner's test of the drawn mask: the 2 x 2 pixels around cell (1, 2)'s
    # centre average its 3 x 3 neighbourhood with weights 1/16, 7/8, 1/16 along each axis.
    rng = np.random.default_rng(0)
    mask = rng.uniform(size=(8, 8))
    up = saliency_parts.upsample_bilinear(mask, 32, 32)
    weights = np.array([1 / 16, 7 / 8, 1 / 16])
    expected = (np.outer(weights, weights) * mask[0:3, 1:4]).sum()
    assert up[5:7, 9:11].mean() == pytest.approx(expected)
    # Edges clamp: the first row is the first row's values stretched.
    np.testing.assert_allclose(up[0, :2], mask[0, 0])


def test_mass_is_the_share_of_the_map_above_its_floor():
    parts = np.array([[0, 0], [1, 2]])
    mass, area = saliency_parts.step_mass(np.array([[0.0, 0.0], [3.0, 1.0]]), parts, 4)
    np.testing.assert_allclose(mass, [0, 0.75, 0.25, 0])
    np.testing.assert_allclose(area, [0.5, 0.25, 0.25, 0])
    # An attention mask's floor (0.5 everywhere) does not count: only what rises above it.
    raised, _ = saliency_parts.step_mass(np.array([[0.5, 0.5], [0.8, 0.6]]), parts, 4)
    np.testing.assert_allclose(raised, [0, 0.75, 0.25, 0])
    # A flat map says nothing about where the model looks.
    flat, _ = saliency_parts.step_mass(np.full((2, 2), 0.3), parts, 4)
    assert np.isnan(flat).all()


def explained_json(tmp_path, run, model, scenario, seed, looks_at, steps=10):
    """A `vacm saliency` JSON of an episode whose map is exactly one part's pixels at the
    frame's resolution (or random noise, with None), played here as the learner would."""
    env = gym.make(VALVE_SCREW_ID, scenario=scenario)
    env.reset(seed=0)
    observation, _ = env.reset(seed=seed, options={"scenario": scenario})
    rng = np.random.default_rng(seed)
    records = []
    for step in range(steps):
        parts = env.unwrapped.part_segmentation()
        if looks_at is None:
            drawn = rng.uniform(0.4, 0.6, parts.shape)
        else:
            drawn = (parts == SEGMENT_PARTS.index(looks_at)).astype(float)
        action = rng.uniform(0, 1, 6).astype(np.float32)
        records.append(
            {
                "step": step,
                "frame_crc32c": crc32c(observation["image"].tobytes()),
                "map": drawn.ravel().tolist(),
                "map_hw": list(parts.shape),
                "action": action.tolist(),
                "success": 0.5,
            }
        )
        observation, *_ = env.step(action)
    env.close()
    entry = {
        "run": run,
        "model": model,
        "env": VALVE_SCREW_ID,
        "env_options": ["action_mode=paper"],
        "episode_seed": seed,
        "kind": "perturbation",
        "frame_hw": [32, 32],
        "steps": records,
    }
    path = tmp_path / f"{run.replace('/', '-')}-{scenario}-{seed}.json"
    path.write_text(json.dumps({"scenario": scenario, "episode_seed": seed, "runs": [entry]}))
    return path


def test_a_map_on_the_valve_puts_all_its_mass_there(tmp_path):
    paths = [
        explained_json(tmp_path, f"runs/a{seed}", "vision", "env_dynamics", seed, "valve")
        for seed in (3, 4)
    ]
    paths.append(explained_json(tmp_path, "runs/b", "sac", "env_dynamics", 3, None))
    out = tmp_path / "parts" / "parts.png"
    cli.main(["saliency-parts", *map(str, paths), "--out", str(out)])
    # Strict JSON: NaN would stop a browser's JSON.parse.
    cells = json.loads(
        out.with_suffix(".json").read_text(),
        parse_constant=lambda name: pytest.fail(f"{name} in the JSON"),
    )["cells"]
    valve = {c["model"]: c for c in cells if c["part"] == "valve"}
    # Replayed frame by frame, the valve's pixels are exactly where the map was.
    assert valve["vision"]["mass"] == pytest.approx(1.0)
    assert valve["vision"]["runs"] == 2 and valve["vision"]["episodes"] == 2
    assert valve["vision"]["concentration"] > 2
    # A noise map's mass is about the area; one run has no interval.
    assert valve["sac"]["mass"] == pytest.approx(valve["sac"]["area"], abs=0.02)
    assert valve["sac"]["mass_ci_low"] is None
    assert out.stat().st_size > 10_000
    assert (tmp_path / "parts" / "parts-runs.csv").read_text().count("\n") == 3 * len(
        SEGMENT_PARTS
    ) + 1


def test_a_json_without_frame_checksums_is_refused(tmp_path):
    path = tmp_path / "old.json"
    path.write_text(
        json.dumps({"scenario": "base", "runs": [{"model": "sac", "run": "r", "steps": [{}]}]})
    )
    with pytest.raises(ValueError, match="before saliency recorded frame checksums"):
        saliency_parts.measure([path])
    # Its own output, given back by a glob, is not an explained episode.
    path.write_text(json.dumps({"parts": [], "cells": []}))
    with pytest.raises(ValueError, match="not a vacm saliency JSON"):
        saliency_parts.measure([path])
