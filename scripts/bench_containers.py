"""Env steps/s of 1, 2 and 3 env workers as local processes and as containers, side by side.

    .venv/bin/python scripts/bench_containers.py [--workers 1,2,3] [--seconds 20] [--json F]

Each worker hosts K valve envs (the compose default, paper action mode). One client thread
per worker, in this process, steps its worker's K envs with random actions for
``--seconds`` after a warm-up; the figure is the env steps all workers made per second.
Processes and containers are driven by the same client over the same gRPC, so their
ratio is the containers' overhead (bridge network, overlay file system, no CPU limit).
Needs the image vacm/envserver:latest (docker/build-images.sh). Prints figures; asserts
nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from contextlib import ExitStack, contextmanager

import numpy as np
from envserver.remote import RemoteVectorEnv

IMAGE = "vacm/envserver:latest"
NETWORK = "vacm-bench"
WARMUP_STEPS = 20  # steps per worker before the clock starts (first renders, JIT caches)


def worker_args(num_envs: int) -> list[str]:
    return ["--env", "vacm/ValveScrew-v0", "--num-envs", str(num_envs), "-o", "action_mode=paper"]


@contextmanager
def local_worker(num_envs: int):
    process = subprocess.Popen(
        [sys.executable, "-m", "envserver", "serve", "--port", "0", *worker_args(num_envs)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = process.stdout.readline()
        if not line.startswith("listening on "):
            raise RuntimeError(f"worker did not start: {line!r}")
        yield line.split()[-1]
    finally:
        process.terminate()
        process.wait(timeout=20)


@contextmanager
def container_worker(index: int, num_envs: int):
    name = f"vacm-bench-{index}"
    subprocess.run(["docker", "rm", "-f", name], capture_output=True)
    subprocess.run(
        ["docker", "run", "-d", "--rm", "--name", name, "--network", NETWORK, IMAGE]
        + ["--port", "50051", "--bind", "0.0.0.0", *worker_args(num_envs)],
        check=True,
        capture_output=True,
    )
    try:
        ip = subprocess.run(
            [
                "docker",
                "inspect",
                "-f",
                f'{{{{(index .NetworkSettings.Networks "{NETWORK}").IPAddress}}}}',
                name,
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        yield f"{ip}:50051"
    finally:
        subprocess.run(["docker", "rm", "-f", name], capture_output=True)


def connect(address: str, wait_s: float = 120) -> RemoteVectorEnv:
    started = time.monotonic()
    while True:
        try:
            return RemoteVectorEnv(address, timeout=60)
        except Exception:
            if time.monotonic() - started > wait_s:
                raise
            time.sleep(0.5)


def drive(envs: list[RemoteVectorEnv], seconds: float) -> float:
    """Env steps per second of all workers, each stepped by its own thread."""
    counts = [0] * len(envs)
    start = threading.Barrier(len(envs) + 1)
    stop = threading.Event()

    def run(i: int, env: RemoteVectorEnv) -> None:
        rng = np.random.default_rng(i)
        env.reset(seed=100 * i)
        for _ in range(WARMUP_STEPS):
            env.step(rng.random((env.num_envs, 6), dtype=np.float32))
        start.wait()
        while not stop.is_set():
            env.step(rng.random((env.num_envs, 6), dtype=np.float32))
            counts[i] += env.num_envs

    threads = [threading.Thread(target=run, args=(i, e)) for i, e in enumerate(envs)]
    for thread in threads:
        thread.start()
    start.wait()
    began = time.perf_counter()
    time.sleep(seconds)
    stop.set()
    for thread in threads:
        thread.join()
    return sum(counts) / (time.perf_counter() - began)


def measure(kind: str, workers: int, num_envs: int, seconds: float) -> float:
    with ExitStack() as stack:
        if kind == "process":
            addresses = [stack.enter_context(local_worker(num_envs)) for _ in range(workers)]
        else:
            addresses = [stack.enter_context(container_worker(i, num_envs)) for i in range(workers)]
        envs = [connect(a) for a in addresses]
        try:
            return drive(envs, seconds)
        finally:
            for env in envs:
                env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", default="1,2,3", help="worker counts to measure")
    parser.add_argument("--num-envs", type=int, default=4, help="K, envs per worker")
    parser.add_argument("--seconds", type=float, default=20.0, help="measured time per setting")
    parser.add_argument("--json", help="write the figures here as JSON")
    args = parser.parse_args()
    subprocess.run(["docker", "network", "create", NETWORK], capture_output=True)
    results = []
    try:
        for workers in [int(w) for w in args.workers.split(",")]:
            # Alternated, so that a change in the machine's load hits both alike.
            row = {"workers": workers, "num_envs": args.num_envs}
            for kind in ("process", "container"):
                row[kind] = measure(kind, workers, args.num_envs, args.seconds)
            row["container_over_process"] = row["container"] / row["process"]
            results.append(row)
            print(
                f"{workers} worker(s) x K={args.num_envs}: processes {row['process']:7.1f} "
                f"env steps/s, containers {row['container']:7.1f} env steps/s, "
                f"ratio {row['container_over_process']:.3f}",
                flush=True,
            )
    finally:
        subprocess.run(["docker", "network", "rm", NETWORK], capture_output=True)
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"seconds": args.seconds, "results": results}, file, indent=2)


if __name__ == "__main__":
    main()
