"""Benchmarks of the valve env and of the env service. Print figures; assert nothing.

    python -m envserver.bench [--steps N]
    python -m envserver.bench --service [--steps N]

In one run, on the states of a scripted-gait episode:
(a) ms per control step of the 40 physics substeps alone, (b) ms per 32x32 render with
docs/design.md's settings only, (c) ms per render with the project's settings (frustum culling),
(d) ms per whole ``env.step``; then steps/s of K = 1, 2, 4 envs, stepped in one process
(``SyncVectorEnv``) and one process per env (``AsyncVectorEnv``). Targets: (c) at least 3x
faster than (b); (d) within 1.2x of (a) + (c).

``--service``: steps/s of K envs in-process (``SyncVectorEnv``) and through a worker process
on loopback (``RemoteVectorEnv``), K = 1 and 8, the valve env and the mock, with p50/p99
step latency. Target: with K = 8 the service reaches 0.9x in-process throughput on the
valve env.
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
    its state copied for (a)), one at docs/design.md's quality; their physics is identical, so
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
        return _vector_rate(envs, steps)[0]
    finally:
        envs.close()


def _vector_rate(envs, steps: int) -> tuple[float, list[float]]:
    """Env steps/s (summed over envs) and per-step latencies (s) under random actions."""
    envs.reset(seed=0)
    envs.action_space.seed(0)
    for _ in range(3):
        envs.step(envs.action_space.sample())
    latencies = []
    start = time.perf_counter()
    for _ in range(steps):
        actions = envs.action_space.sample()
        begin = time.perf_counter()
        envs.step(actions)
        latencies.append(time.perf_counter() - begin)
    return steps * envs.num_envs / (time.perf_counter() - start), latencies


def bench_service(env_id: str, num_envs: int, steps: int) -> dict[str, float]:
    import subprocess
    import sys

    from envserver.remote import RemoteVectorEnv

    local = gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id)] * num_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
    )
    try:
        local_rate, local_latency = _vector_rate(local, steps)
    finally:
        local.close()
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "envserver",
            "serve",
            "--env",
            env_id,
            "--num-envs",
            str(num_envs),
            "--port",
            "0",
            "--log-level",
            "WARNING",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        address = worker.stdout.readline().split()[-1]
        remote = RemoteVectorEnv(address)
        try:
            remote_rate, remote_latency = _vector_rate(remote, steps)
        finally:
            remote.close()
    finally:
        worker.terminate()
        worker.wait(timeout=10)
    return {
        "local": local_rate,
        "remote": remote_rate,
        "local_p50": 1000 * float(np.percentile(local_latency, 50)),
        "p50": 1000 * float(np.percentile(remote_latency, 50)),
        "p99": 1000 * float(np.percentile(remote_latency, 99)),
    }


def main_service(steps: int) -> None:
    print(f"env service benchmark: loopback gRPC, worker in its own process, {steps} steps each")
    print(
        f"{'env':<20} {'K':>2} {'in-process':>12} {'service':>12} {'ratio':>6} "
        f"{'p50 ms':>8} {'p99 ms':>8}"
    )
    for env_id, scale in ((VALVE_SCREW_ID, 1), ("vacm/Mock-v0", 10)):
        for num_envs in (1, 8):
            figures = bench_service(env_id, num_envs, max(steps * scale // num_envs, 20))
            ratio = figures["remote"] / figures["local"]
            note = ""
            if env_id == VALVE_SCREW_ID and num_envs == 8:
                note = f"  (target >= 0.9x: {'met' if ratio >= 0.9 else 'MISSED'})"
            print(
                f"{env_id:<20} {num_envs:>2} {figures['local']:>8.1f} st/s "
                f"{figures['remote']:>8.1f} st/s {ratio:>5.2f}x {figures['p50']:>8.2f} "
                f"{figures['p99']:>8.2f}{note}"
            )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=400, help="control steps per measurement")
    parser.add_argument("--service", action="store_true", help="benchmark the env service")
    args = parser.parse_args(argv)
    if args.service:
        main_service(args.steps)
        return
    print(
        f"valve env benchmark: MUJOCO_GL={envserver.GL_BACKEND}, "
        f"LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}, mujoco {mujoco.__version__}"
    )
    parts = bench_parts(args.steps)
    speedup = parts["design"] / parts["fast"]
    overhead = parts["step"] / (parts["physics"] + parts["fast"])
    print(f"(a) physics, {FRAME_SKIP} substeps        {parts['physics']:7.2f} ms/step")
    print(f"(b) render 32x32, docs/design.md settings {parts['design']:7.2f} ms")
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
