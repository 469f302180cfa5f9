"""docker/compose.yaml with the real containers: the learner and mock-env workers built by
docker/build-images.sh, on this machine's Docker Engine.

One compose project lives through the module, and the tests run in file order, each
changing the fleet and checking what the learner's metrics (in the `runs` volume) say:
workers serve, a killed worker is dropped and used again once started, a worker cut off
the network is dropped and used again once reconnected, a third replica is found, a
killed learner resumes from its checkpoint, and `down -v` leaves nothing behind.

Run: docker/build-images.sh && .venv/bin/python -m pytest tests/compose
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROJECT = "vacmtest"
FILES = [
    "-f",
    str(ROOT / "docker" / "compose.yaml"),
    "-f",
    str(Path(__file__).with_name("override.yaml")),
]
NETWORK = f"{PROJECT}_default"
VOLUME = f"{PROJECT}_runs"
RUN = "/runs/test"


def compose_command() -> list[str]:
    """Compose v2 (`docker compose`) where it is installed, else the v1 tool."""
    v2 = subprocess.run(["docker", "compose", "version"], capture_output=True, check=False)
    return ["docker", "compose"] if v2.returncode == 0 else ["docker-compose"]


COMPOSE = compose_command()


def docker(*args: str, check: bool = True, timeout: float = 300) -> str:
    result = subprocess.run(
        ["docker", *args], capture_output=True, text=True, timeout=timeout, check=False
    )
    if check and result.returncode != 0:
        raise AssertionError(f"docker {' '.join(args)}: {result.stderr.strip()}")
    return result.stdout


def compose(*args: str, timeout: float = 300) -> str:
    result = subprocess.run(
        [*COMPOSE, "-p", PROJECT, *FILES, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        cwd=ROOT,
    )
    if result.returncode != 0:
        raise AssertionError(f"{' '.join(COMPOSE)} {' '.join(args)}: {result.stderr.strip()}")
    return result.stdout


def container(service: str, index: int = 1) -> str:
    """The id of a service's container number `index` (names differ between Compose v1
    and v2; the labels do not)."""
    labels = [
        f"com.docker.compose.project={PROJECT}",
        f"com.docker.compose.service={service}",
        f"com.docker.compose.container-number={index}",
    ]
    found = docker("ps", "-aq", *[f"--filter=label={label}" for label in labels]).split()
    assert len(found) == 1, f"{service} {index}: {found}"
    return found[0]


def worker_container(index: int) -> str:
    return container("envserver", index)


def address_of(container: str) -> str:
    ip = docker(
        "inspect",
        "-f",
        f'{{{{(index .NetworkSettings.Networks "{NETWORK}").IPAddress}}}}',
        container,
    ).strip()
    assert ip, f"{container} has no address on {NETWORK}"
    return f"{ip}:50051"


def read_file(path: str) -> str:
    """A file of the run volume, through the learner's container (running or not)."""
    with tempfile.TemporaryDirectory() as folder:
        target = Path(folder) / "copy"
        result = subprocess.run(
            ["docker", "cp", f"{container('learner')}:{path}", str(target)],
            capture_output=True,
            timeout=60,
        )
        return target.read_text() if result.returncode == 0 else ""


def records() -> list[dict]:
    lines = read_file(f"{RUN}/metrics.jsonl").splitlines()
    parsed = []
    for line in lines:
        with contextlib.suppress(json.JSONDecodeError):  # a line being written
            parsed.append(json.loads(line))
    return parsed


def env_steps(found: list[dict]) -> int:
    return max((r.get("env_steps", 0) for r in found if r["kind"] == "episode"), default=0)


def connections(found: list[dict]) -> dict[str, int]:
    """Worker slot by address, from the learner's `connected` events."""
    return {r["address"]: r["worker"] for r in found if r.get("event") == "connected"}


def wait_for(what: str, condition: Callable[[], object], timeout: float = 180) -> object:
    started = time.monotonic()
    while time.monotonic() - started < timeout:
        value = condition()
        if value:
            return value
        time.sleep(1)
    logs = subprocess.run(
        ["docker", "logs", "--tail", "40", container("learner")], capture_output=True, text=True
    )
    raise AssertionError(f"timed out waiting for {what}; learner log:\n{logs.stderr[-4000:]}")


def rejoined(address: str, seen: int) -> list[dict] | None:
    """The records, once `address` has connected and played an episode after record `seen`."""
    found = records()
    later = found[seen:]
    slots = [
        r["worker"] for r in later if r.get("event") == "connected" and r["address"] == address
    ]
    if slots and any(r["kind"] == "episode" and r["worker"] == slots[-1] for r in later):
        return found
    return None


def episodes_after(found: list[dict], worker: int, steps: int) -> int:
    return sum(
        1
        for r in found
        if r["kind"] == "episode" and r["worker"] == worker and r["env_steps"] > steps
    )


def check_no_episode_spans_a_cut(found: list[dict]) -> None:
    """Every episode of a worker's session is reported between that session's connection
    and its end: none is finished with steps of a Session that has dropped."""
    ended: set[tuple[int, int]] = set()
    for r in found:
        if r.get("event") in ("dropped",):
            ended.add((r["worker"], r["session"]))
        if r["kind"] == "episode":
            assert (r["worker"], r["session"]) not in ended, r
            assert r["steps"] == 20, r  # the override's episode length: only whole episodes


@pytest.fixture(scope="module", autouse=True)
def project():
    for image in ("vacm/envserver:latest", "vacm/learner:latest"):
        assert docker("image", "ls", "-q", image).strip(), (
            f"{image} is missing: run docker/build-images.sh first"
        )
    compose("down", "-v", "--remove-orphans")
    compose("up", "-d", "--scale", "envserver=2")
    yield
    compose("down", "-v", "--remove-orphans", timeout=120)


def test_training_progresses_and_both_workers_serve():
    found = wait_for(
        "episodes from both workers and updates",
        lambda: (
            (r := records())
            and len({e["worker"] for e in r if e["kind"] == "episode"}) == 2
            and any(t["kind"] == "train" for t in r)
            and r
        ),
    )
    addresses = {address_of(worker_container(i)) for i in (1, 2)}
    assert set(connections(found)) == addresses


def test_a_killed_worker_is_dropped_and_used_again_once_started():
    killed = worker_container(1)
    address = address_of(killed)
    worker = connections(records())[address]
    docker("kill", killed)
    at_kill = env_steps(records())
    found = wait_for(
        "the killed worker's slot dropped or retired",
        lambda: (
            (r := records())
            and any(e.get("event") in ("dropped", "retired") and e["worker"] == worker for e in r)
            and r
        ),
    )
    # Training goes on with the other worker.
    other = next(w for a, w in connections(found).items() if a != address)
    wait_for("episodes of the other worker", lambda: episodes_after(records(), other, at_kill) >= 3)
    seen = len(records())
    docker("start", killed)
    back = address_of(killed)
    found = wait_for("the restarted worker connected and playing", lambda: rejoined(back, seen))
    check_no_episode_spans_a_cut(found)


def test_a_worker_cut_off_the_network_is_dropped_and_used_again_when_reconnected():
    cut = worker_container(2)
    address = address_of(cut)
    worker = connections(records())[address]
    seen = len(records())
    docker("network", "disconnect", NETWORK, cut)
    wait_for(
        "the cut worker dropped or retired",
        lambda: any(
            r.get("event") in ("dropped", "retired") and r["worker"] == worker
            for r in records()[seen:]
        ),
        timeout=60,
    )
    seen = len(records())
    docker("network", "connect", "--alias", "envserver", NETWORK, cut)
    back = address_of(cut)
    found = wait_for("the reconnected worker connected and playing", lambda: rejoined(back, seen))
    check_no_episode_spans_a_cut(found)


def test_a_third_replica_is_found_while_training_goes_on():
    seen = len(records())
    compose("up", "-d", "--no-recreate", "--scale", "envserver=3")
    third = address_of(worker_container(3))
    found = wait_for("the third worker connected and playing", lambda: rejoined(third, seen))
    assert len({r["worker"] for r in found[seen:] if r["kind"] == "episode"}) == 3


def saved_state() -> dict | None:
    """The state of the run's whole checkpoint: checkpoint/, or the copy a kill left aside
    while renaming (which the next start puts back)."""
    for folder in ("checkpoint", ".checkpoint-previous"):
        text = read_file(f"{RUN}/{folder}/state.json")
        if text:
            return json.loads(text)
    return None


def saved_env_steps() -> int | None:
    state = saved_state()
    return state["counters"]["env_steps"] if state else None


def test_a_killed_learner_resumes_from_its_last_checkpoint():
    wait_for("a checkpoint", saved_env_steps)
    docker("kill", container("learner"))
    state = saved_state()
    assert state is not None and state["counters"]["env_steps"] > 0
    saved = state["counters"]["env_steps"]
    seen = len(records())
    # The replay the learner held when the checkpoint was written (its train records).
    held = [r["replay"] for r in records() if r["kind"] == "train" and r["env_steps"] <= saved]
    docker("start", container("learner"))
    runs = wait_for(
        "a resumed run",
        lambda: [
            json.loads(line)
            for line in read_file(f"{RUN}/runs.jsonl").splitlines()
            if json.loads(line)["resumed"]
        ],
    )
    assert len(runs) == 1
    # The resumed run counts on from the checkpoint: its first episodes are past it.
    after = wait_for(
        "episodes after the resume",
        lambda: [r for r in records()[seen:] if r["kind"] == "episode"],
    )
    assert min(r["env_steps"] for r in after) > saved, (saved, after[:3])
    # It resumed with its replay: exactly what the checkpoint covered, nothing dropped, and
    # as much as the learner held before the checkpoint (the episodes stored after it, in
    # flight at the kill, are the only ones it lacks; a full ring of 20000 slots holds
    # one 20-step episode more or less from one moment to the next).
    covered = state["replay"]["transitions"]
    restored = wait_for(
        "the restored replay", lambda: [r for r in records()[seen:] if r["kind"] == "replay"]
    )
    assert len(restored) == 1, restored
    assert restored[0]["transitions"] == covered > 0, (covered, restored)
    assert restored[0]["dropped"] == 0, restored
    assert covered + 20 >= (held[-1] if held else 0), (covered, held[-3:])
    logs = subprocess.run(
        ["docker", "logs", container("learner")], capture_output=True, text=True
    ).stderr
    assert f"env_steps={saved}" in logs and "resumed" in logs, logs[-2000:]


def test_down_leaves_nothing_behind():
    compose("down", "-v", "--remove-orphans", timeout=120)
    assert (
        docker("ps", "-aq", "--filter", f"label=com.docker.compose.project={PROJECT}").strip() == ""
    )
    assert VOLUME not in docker("volume", "ls", "-q").split()
    assert NETWORK not in docker("network", "ls", "--format", "{{.Name}}").split()
