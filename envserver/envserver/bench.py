"""Benchmarks of the valve env. Prints figures; asserts nothing.

    python -m envserver.bench [--steps N]

In one run, on the states of a scripted-gait episode:
(a) ms per control step of the 40 physics substeps alone, (b) ms per 32x32 render with
DESIGN.md's settings only, (c) ms per render with the project's settings (frustum culling),
(d) ms per whole ``env.step``; then steps/s of K = 1, 2, 4 envs, stepped in one process
(``SyncVectorEnv``) and one process per env (``AsyncVectorEnv``). Targets: (c) at least 3x
faster than (b); (d) within 1.2x of (a) + (c).
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import mujoco
import numpy as np

import envserver  # noqa: F401  (registers the env, picks the GL backend)
from envserver.policies import gait_action
from envserver.registration import VALVE_SCREW_ID
from envserver.valve_env import FRAME_SKIP


def _ms(seconds: list[float]) -> float:
    return 1000 * float(np.median(seconds))


def bench_parts(steps: int) -> dict[str, float]:
    """Median ms of (a)-(d) over ``steps`` control steps of gait episodes.

    Two envs take the same actions: one at the project's render quality (timed for (d), and
    its state copied for (a)), one at DESIGN.md's quality; their physics is identical, so
    (b) and (c) render the same state.
    """
    fast = gym.make(VALVE_SCREW_ID, action_mode="robel")
    design = gym.make(VALVE_SCREW_ID, action_mode="robel", render_quality="design")
    times: dict[str, list[float]] = {"physics": [], "design": [], "fast": [], "step": []}
    try:
        for step in range(steps):
            episode_step = step % fast.unwrapped.episode_steps
            if episode_step == 0:
                fast.reset(seed=step)
                design.reset(seed=step)
            action = gait_action(fast, episode_step)
            start = time.perf_counter()
            fast.step(action)
            times["step"].append(time.perf_counter() - start)
            design.step(action)
            model = fast.unwrapped.model
            data = mujoco.MjData(model)
            mujoco.mj_copyData(data, model, fast.unwrapped.data)
            start = time.perf_counter()
            mujoco.mj_step(model, data, nstep=FRAME_SKIP)
            times["physics"].append(time.perf_counter() - start)
            for name, env in (("design", design), ("fast", fast)):
                start = time.perf_counter()
                env.unwrapped.renderer.render(env.unwrapped.data)
                times[name].append(time.perf_counter() - start)
    finally:
        fast.close()
        design.close()
    return {name: _ms(values) for name, values in times.items()}


def bench_vector(num_envs: int, asynchronous: bool, steps: int) -> float:
    """Env steps per second (summed over envs) of ``num_envs`` envs under random actions."""
    make = [lambda: gym.make(VALVE_SCREW_ID)] * num_envs
    if asynchronous:
        # spawn: no child inherits the parent's GL state.
        envs = gym.vector.AsyncVectorEnv(make, context="spawn")
    else:
        envs = gym.vector.SyncVectorEnv(make)
    try:
        envs.reset(seed=0)
        envs.action_space.seed(0)
        for _ in range(5):
            envs.step(envs.action_space.sample())
        start = time.perf_counter()
        for _ in range(steps):
            envs.step(envs.action_space.sample())
        return steps * num_envs / (time.perf_counter() - start)
    finally:
        envs.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=400, help="control steps per measurement")
    args = parser.parse_args(argv)
    print(
        f"valve env benchmark: MUJOCO_GL={envserver.GL_BACKEND}, "
        f"LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}, mujoco {mujoco.__version__}"
    )
    parts = bench_parts(args.steps)
    speedup = parts["design"] / parts["fast"]
    overhead = parts["step"] / (parts["physics"] + parts["fast"])
    print(f"(a) physics, {FRAME_SKIP} substeps        {parts['physics']:7.2f} ms/step")
    print(f"(b) render 32x32, DESIGN.md settings {parts['design']:7.2f} ms")
    print(
        f"(c) render 32x32, project settings   {parts['fast']:7.2f} ms   "
        f"{speedup:.1f}x faster than (b) (target >= 3x: {'met' if speedup >= 3 else 'MISSED'})"
    )
    print(
        f"(d) whole env.step                   {parts['step']:7.2f} ms   "
        f"{overhead:.2f}x (a)+(c) (target <= 1.2x: {'met' if overhead <= 1.2 else 'MISSED'})"
    )
    vector_steps = max(args.steps // 4, 20)
    for num_envs in (1, 2, 4):
        sync = bench_vector(num_envs, False, vector_steps)
        asynchronous = bench_vector(num_envs, True, vector_steps)
        print(
            f"K = {num_envs}: {sync:7.1f} steps/s in one process, "
            f"{asynchronous:7.1f} steps/s one process per env"
        )


if __name__ == "__main__":
    main()
