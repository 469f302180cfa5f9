"""The Docker files, tested without a Docker engine: the compose file's shape, and its
commands run as plain processes."""

import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker" / "compose.yaml"
DOCKERFILE = ROOT / "docker" / "Dockerfile.envserver"
LEARNER = ROOT / "target" / "release" / "vacm"


VARIABLE = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def with_defaults(text: str) -> str:
    """Compose's interpolation with nothing set: ``${VAR:-default}`` becomes the default."""
    return VARIABLE.sub(lambda m: m.group(2) or "", text)


def compose():
    config = yaml.safe_load(with_defaults(COMPOSE.read_text()))
    for service in config["services"].values():  # compose passes every argument as text
        service["command"] = [str(arg) for arg in service["command"]]
    return config


def test_every_compose_variable_is_documented_in_the_file_and_the_readme():
    text = COMPOSE.read_text()
    header = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    readme = (ROOT / "README.md").read_text()
    variables = {m.group(1) for m in VARIABLE.finditer(text)}
    assert {"VACM_MODEL", "VACM_ENV_TOKEN", "VACM_ENVS_PER_WORKER"} <= variables
    for variable in variables:
        assert re.search(rf"^#\s+{variable}\b", header, re.M), f"{variable} not in the header"
        assert variable in readme, f"{variable} not in the README"


def test_compose_and_override_flags_exist_in_the_clis():
    """Every flag the compose files pass is one the learner or the worker accepts."""
    learner_help = subprocess.run(
        [str(LEARNER), "train", "--help"], capture_output=True, text=True, check=True
    ).stdout
    worker_help = subprocess.run(
        [sys.executable, "-m", "envserver", "serve", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    override = yaml.safe_load((ROOT / "tests" / "compose" / "override.yaml").read_text())
    _, learner_cmd = entrypoint_and_cmd(ROOT / "docker" / "Dockerfile.learner")
    _, worker_cmd = entrypoint_and_cmd(DOCKERFILE)
    images = {"learner": {"command": learner_cmd[1:]}, "envserver": {"command": worker_cmd}}
    assert learner_cmd[0] == "train"
    for services in (compose()["services"], override["services"], images):
        for name, helptext in (("learner", learner_help), ("envserver", worker_help)):
            for arg in services[name]["command"]:
                if arg.startswith("--"):
                    assert f"{arg} " in helptext or f"{arg}\n" in helptext, (name, arg)


def entrypoint_and_cmd(dockerfile: Path):
    found = {}
    for line in dockerfile.read_text().splitlines():
        for key in ("ENTRYPOINT", "CMD"):
            if line.startswith(key + " "):
                found[key] = yaml.safe_load(line[len(key) + 1 :])
    return found["ENTRYPOINT"], found["CMD"]


def test_compose_file_is_well_formed():
    config = compose()
    worker = config["services"]["envserver"]
    assert (ROOT / "docker" / worker["build"]["context"] / worker["build"]["dockerfile"]).is_file()
    assert worker["stop_signal"] == "SIGTERM"
    assert "replicas" not in worker.get("deploy", {})  # scaled with --scale, not pinned
    assert worker["healthcheck"]["test"][:4] == ["CMD", "python", "-m", "envserver"]


def test_dockerfile_copies_what_exists():
    for line in DOCKERFILE.read_text().splitlines():
        if line.startswith("COPY ") and "--from" not in line:
            source = line.split()[1]
            assert (ROOT / source).exists(), line


def test_compose_worker_command_runs_as_a_process():
    """The container's entrypoint + the compose command, as a process on a free port."""
    entrypoint, _ = entrypoint_and_cmd(DOCKERFILE)
    command = list(compose()["services"]["envserver"]["command"])
    command[command.index("--port") + 1] = "0"
    command[command.index("--bind") + 1] = "127.0.0.1"
    assert entrypoint[:3] == ["python", "-m", "envserver"]
    process = subprocess.Popen(
        [sys.executable, *entrypoint[1:], *command], stdout=subprocess.PIPE, text=True
    )
    try:
        line = process.stdout.readline()
        assert line.startswith("listening on "), shlex.join(command)
        address = line.split()[-1]
        health = compose()["services"]["envserver"]["healthcheck"]["test"][1:]
        health = [address if arg == "127.0.0.1:50051" else arg for arg in health]
        result = subprocess.run(
            [sys.executable, *health[1:]], capture_output=True, text=True, timeout=30
        )
        assert result.returncode == 0 and "SERVING" in result.stdout, result.stderr
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()


def test_health_command_fails_when_nothing_listens():
    result = subprocess.run(
        [sys.executable, "-m", "envserver", "health", "127.0.0.1:1", "--timeout", "1"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 1
    assert "UNAVAILABLE" in result.stderr or "DEADLINE" in result.stderr


def test_image_and_compose_serve_the_same_env():
    _, default_cmd = entrypoint_and_cmd(DOCKERFILE)
    command = compose()["services"]["envserver"]["command"]
    assert default_cmd[default_cmd.index("--env") + 1] == command[command.index("--env") + 1]
    assert command[command.index("--bind") + 1] == "0.0.0.0"  # reachable from the learner


def test_compose_learner_command_runs_as_a_process(tmp_path):
    """The learner's compose command against a worker made from the worker's compose
    command, both as processes: the service name becomes the worker's loopback address."""
    worker_command = list(compose()["services"]["envserver"]["command"])
    worker_command[worker_command.index("--port") + 1] = "0"
    worker_command[worker_command.index("--bind") + 1] = "127.0.0.1"
    worker_command[worker_command.index("--num-envs") + 1] = "2"
    worker = subprocess.Popen(
        [sys.executable, "-m", "envserver", "serve", *worker_command],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        address = worker.stdout.readline().split()[-1]
        command = list(compose()["services"]["learner"]["command"])
        assert command[command.index("--env-addr") + 1] == "envserver:50051"
        command[command.index("--env-addr") + 1] = address
        command[command.index("--out") + 1] = str(tmp_path / "run")
        command[command.index("--steps") + 1] = "120"
        short = [
            "--set",
            "sac.warmup_steps=40",
            "--set",
            "sac.batch=32",
            "--set",
            "sac.sequence=8",
            "--set",
            "run.eval_episodes=0",
        ]
        result = subprocess.run(
            [str(LEARNER), *command, *short], capture_output=True, text=True, timeout=600
        )
        assert result.returncode == 0, result.stderr[-3000:]
        assert (tmp_path / "run" / "checkpoint" / "model.safetensors").is_file()
        assert '"env_steps": ' in result.stdout
    finally:
        worker.terminate()
        worker.wait(timeout=10)


def test_learner_image_copies_what_exists():
    for line in (ROOT / "docker" / "Dockerfile.learner").read_text().splitlines():
        if line.startswith("COPY ") and "--from" not in line:
            for source in line.split()[1:-1]:
                assert (ROOT / source).exists(), line


def test_one_port_throughout_the_compose_file_and_the_image():
    """The worker's --port is the port it exposes, its health check dials, the image's
    HEALTHCHECK and EXPOSE name, and the learner's --env-addr reaches."""
    services = compose()["services"]
    worker = services["envserver"]["command"]
    port = worker[worker.index("--port") + 1]
    assert services["envserver"]["expose"] == [port]
    assert services["envserver"]["healthcheck"]["test"][-1] == f"127.0.0.1:{port}"
    learner = services["learner"]["command"]
    assert learner[learner.index("--env-addr") + 1] == f"envserver:{port}"
    dockerfile = DOCKERFILE.read_text()
    assert f"EXPOSE {port}" in dockerfile
    assert f'"127.0.0.1:{port}"' in dockerfile
