"""The env service over real sockets: equality with in-process envs, errors, lifecycle."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import grpc
import gymnasium as gym
import numpy as np
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc

from envserver.registration import MOCK_ID, VALVE_SCREW_ID
from envserver.remote import RemoteEnvError, RemoteVectorEnv
from envserver.service import MAX_MESSAGE_BYTES, EnvService, SpaceError, _executed_action
from envserver.tensors import from_tensor, to_tensor
from envserver.valve_env import CRITIC_INFO_KEYS
from vacm.env.v1 import env_service_pb2 as pb
from vacm.env.v1 import env_service_pb2_grpc as pb_grpc

RPC_TIMEOUT = 30


def stub_for(address):
    channel = grpc.insecure_channel(address)
    return channel, pb_grpc.EnvServiceStub(channel)


def run_session(address, requests):
    """Sends ``requests`` on one Session; returns the responses (raises grpc.RpcError)."""
    channel, stub = stub_for(address)
    with channel:
        ids = [pb.SessionRequest(id=i, **r) for i, r in enumerate(requests)]
        return list(stub.Session(iter(ids), timeout=RPC_TIMEOUT))


def reset_request(seeds):
    return {"reset": pb.ResetRequest(envs=[pb.EnvReset(seed=s) for s in seeds])}


def step_request(actions):
    return {"step": pb.StepRequest(actions=to_tensor(np.asarray(actions)))}


def assert_session_works(address, num_envs, action_shape=(6,)):
    responses = run_session(
        address,
        [
            reset_request(range(num_envs)),
            step_request(np.full((num_envs, *action_shape), 0.5, np.float32)),
        ],
    )
    assert [r.id for r in responses] == [0, 1]


def reference_envs(env_id, num_envs, **kwargs):
    return gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, **kwargs)] * num_envs,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )


def compare_with_in_process(address, env_id, num_envs, steps, seed, **kwargs):
    remote = RemoteVectorEnv(address)
    local = reference_envs(env_id, num_envs, **kwargs)
    try:
        a_obs, a_info = remote.reset(seed=seed)
        b_obs, b_info = local.reset(seed=seed)
        for key in b_obs:
            np.testing.assert_array_equal(a_obs[key], b_obs[key])
        np.testing.assert_array_equal(a_info["success"], b_info["success"])
        local.action_space.seed(seed)
        ended = 0
        for _ in range(steps):
            actions = local.action_space.sample()
            a = remote.step(actions)
            b = local.step(actions)
            for key in b[0]:
                np.testing.assert_array_equal(a[0][key], b[0][key])
            # Rewards travel as float32 (the proto's contract).
            np.testing.assert_array_equal(a[1], b[1].astype(np.float32))
            np.testing.assert_array_equal(a[2], b[2])
            np.testing.assert_array_equal(a[3], b[3])
            if "final_obs" in b[4]:
                ended += b[4]["_final_obs"].sum()
                np.testing.assert_array_equal(a[4]["_final_obs"], b[4]["_final_obs"])
                for i in np.flatnonzero(b[4]["_final_obs"]):
                    for key in b[0]:
                        np.testing.assert_array_equal(
                            a[4]["final_obs"][i][key], b[4]["final_obs"][i][key]
                        )
                    assert a[4]["final_info"]["success"][i] == b[4]["final_info"]["success"][i]
            live = ~b[3] & ~b[2]
            np.testing.assert_array_equal(a[4]["success"][live], b[4]["success"][live])
        return ended
    finally:
        remote.close()
        local.close()


@pytest.mark.parametrize("num_envs", [1, 8])
def test_valve_service_equals_in_process(worker, num_envs):
    address, _ = worker(VALVE_SCREW_ID, num_envs, episode_steps=5, scenario="env_dynamics")
    ended = compare_with_in_process(
        address,
        VALVE_SCREW_ID,
        num_envs,
        steps=12,
        seed=7,
        episode_steps=5,
        scenario="env_dynamics",
    )
    assert ended == 2 * num_envs  # crossed two autoresets


def test_an_autoreset_keeps_the_last_resets_options(worker):
    """Reset options hold through the autoresets until the next reset: each episode after
    a random-start reset starts at an angle of its own, after a plain reset at 0 again."""
    address, _ = worker(VALVE_SCREW_ID, 2, episode_steps=2)
    random = json.dumps({"valve_start": "random"})
    still = step_request(np.zeros((2, 6), np.float32))
    responses = run_session(
        address,
        [
            {
                "reset": pb.ResetRequest(
                    envs=[pb.EnvReset(seed=s, options_json=random) for s in (1, 2)]
                )
            },
            still,
            still,
            reset_request([1, 2]),
            still,
            still,
        ],
    )

    def next_starts(result):
        assert len(result.final_observations) == 2
        angles = []
        for final in result.final_observations:
            infos = {entry.name: float(from_tensor(entry.tensor)) for entry in final.reset_info}
            angles.append(infos["valve_angle"])
        return angles

    after_random = next_starts(responses[2].result)
    assert all(abs(angle) > 1e-3 for angle in after_random)
    assert next_starts(responses[5].result) == [0.0, 0.0]


def test_executed_actions_are_sent_where_an_env_played_others(worker):
    """A scripted env's played actions come back as StepResult.executed_actions, the other
    envs' rows as sent; a step where every env played what it was sent carries none."""
    address, _ = worker(VALVE_SCREW_ID, 2, episode_steps=2)
    scripted = json.dumps({"scripted_episodes": 1})
    sent = np.full((2, 6), 0.25, np.float32)
    responses = run_session(
        address,
        [
            {
                "reset": pb.ResetRequest(
                    envs=[pb.EnvReset(seed=3, options_json=scripted), pb.EnvReset(seed=4)]
                )
            },
            step_request(sent),
            step_request(sent),
            step_request(sent),  # after the autoreset: env 0's count is used up
        ],
    )
    assert not responses[0].result.HasField("executed_actions")
    for response in responses[1:3]:
        executed = from_tensor(response.result.executed_actions)
        assert executed.shape == (2, 6)
        assert not np.allclose(executed[0], sent[0])
        np.testing.assert_array_equal(executed[1], sent[1])
    assert not responses[3].result.HasField("executed_actions")


def test_a_malformed_executed_action_is_named():
    """An env's reported action must have the action's shape and be finite; the service
    raises inside the env's step, so the env fails alone (EnvFailure) and is reset."""
    good = _executed_action({"executed_action": [0.5, 1.0]}, (2,))
    assert good.dtype == np.float32 and good.tolist() == [0.5, 1.0]
    with pytest.raises(ValueError, match=re.escape("has shape (3,), the action (2,)")):
        _executed_action({"executed_action": [0.0, 0.0, 0.0]}, (2,))
    with pytest.raises(ValueError, match="is not finite"):
        _executed_action({"executed_action": [0.0, np.nan]}, (2,))


def test_mock_service_equals_in_process(worker):
    address, _ = worker(MOCK_ID, 4, episode_steps=30)
    assert compare_with_in_process(address, MOCK_ID, 4, steps=100, seed=1, episode_steps=30) == 12


def test_spec_describes_the_worker(worker):
    address, _ = worker(VALVE_SCREW_ID, 2, action_mode="robel")
    channel, stub = stub_for(address)
    with channel:
        spec = stub.GetSpec(pb.GetSpecRequest(), timeout=RPC_TIMEOUT)
    assert spec.env_id == VALVE_SCREW_ID and spec.num_envs == 2
    assert [o.name for o in spec.observation] == ["image", "joints"]
    assert list(spec.observation[0].space.shape) == [32, 32, 3]
    assert spec.observation[0].space.dtype == pb.DTYPE_UINT8
    assert list(spec.action.shape) == [9] and spec.action.dtype == pb.DTYPE_FLOAT32
    np.testing.assert_array_equal(from_tensor(spec.action.low), -np.ones(9, np.float32))
    assert spec.max_episode_steps == 80
    assert list(spec.scenarios) == ["base", "object_change", "env_dynamics", "unseen_textures"]
    assert spec.default_scenario == "base"
    assert json.loads(spec.env_kwargs_json) == {"action_mode": "robel"}
    assert {"success", "valve_angle", "target_angle"} <= set(spec.info_keys)
    # The env declares its privileged state, in the critic's order; all are info scalars.
    assert list(spec.critic_info_keys) == list(CRITIC_INFO_KEYS)
    assert set(spec.critic_info_keys) <= set(spec.info_keys)
    # Its training resets' options too, so that a learner need not name them.
    assert json.loads(spec.training_reset_options_json) == {"scripted_episodes": 1}
    assert spec.server_version


def test_serves_other_gymnasium_ids(worker):
    address, _ = worker("Pendulum-v1", 2)
    assert_serves_pendulum(address)
    with pytest.raises(SpaceError, match="not a Box"):
        EnvService("CartPole-v1", 1)
    # Pendulum declares no privileged state; an env that declares a key its info lacks is
    # refused by name.
    assert EnvService("Pendulum-v1", 1).spec().critic_info_keys == []
    gym.register("test/Undeclared-v0", entry_point=lambda: UndeclaredCriticKey())
    with pytest.raises(SpaceError, match="hidden_state"):
        EnvService("test/Undeclared-v0", 1)
    # Nor training reset options; declared ones that are not a JSON object are refused.
    assert EnvService("Pendulum-v1", 1).spec().training_reset_options_json == ""
    gym.register("test/BadTrainingOptions-v0", entry_point=lambda: BadTrainingOptions())
    with pytest.raises(SpaceError, match="training_reset_options"):
        EnvService("test/BadTrainingOptions-v0", 1)


def test_a_float64_action_space_is_served_as_float32(worker):
    # As shimmy's DMC envs declare theirs: the learner sends float32.
    gym.register(
        "test/Float64Action-v0",
        entry_point=lambda: Float64Action(gym.make("Pendulum-v1")),
        max_episode_steps=200,
    )
    address, service = worker("test/Float64Action-v0", 2)
    assert service.spec().action.dtype == pb.DTYPE_FLOAT32
    assert_serves_pendulum(address)


def assert_serves_pendulum(address):
    """The worker at ``address`` plays 2 envs exactly as 2 local Pendulum-v1 envs do."""
    remote = RemoteVectorEnv(address)
    local = reference_envs("Pendulum-v1", 2)
    try:
        np.testing.assert_array_equal(remote.reset(seed=3)[0], local.reset(seed=3)[0])
        actions = np.array([[0.5], [-1.0]], np.float32)
        np.testing.assert_array_equal(remote.step(actions)[0], local.step(actions)[0])
    finally:
        remote.close()
        local.close()


class Float64Action(gym.ActionWrapper):
    """Pendulum with its action space declared float64; it refuses any other dtype."""

    def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float64)

    def action(self, action):
        assert action.dtype == np.float64, action.dtype
        return action.astype(np.float32)


class UndeclaredCriticKey(gym.Env):
    """Declares a critic info key that its info never carries."""

    metadata = {"critic_info_keys": ("hidden_state",)}
    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {"angle": 0.0}


class BadTrainingOptions(UndeclaredCriticKey):
    """Declares training reset options that no JSON object can carry."""

    metadata = {"training_reset_options": {"episodes": {1, 2}}}


BAD_REQUESTS = [
    (
        "wrong action count",
        [step_request(np.zeros((1, 6), np.float32))],
        "INVALID_ARGUMENT",
        r"shape \(1, 6\); expected \(2, 6\)",
    ),
    (
        "wrong action shape",
        [step_request(np.zeros((2, 5), np.float32))],
        "INVALID_ARGUMENT",
        r"shape \(2, 5\)",
    ),
    (
        "wrong dtype",
        [step_request(np.zeros((2, 6), np.float64))],
        "INVALID_ARGUMENT",
        "dtype float64",
    ),
    (
        "NaN action",
        [step_request(np.array([[0.5] * 6, [np.nan] + [0.5] * 5], np.float32))],
        "INVALID_ARGUMENT",
        r"NaN or infinite values for envs \[1\]",
    ),
    (
        "infinite action",
        [step_request(np.array([[np.inf] + [0.5] * 5] * 2, np.float32))],
        "INVALID_ARGUMENT",
        r"envs \[0, 1\]",
    ),
    (
        "truncated tensor",
        [
            {
                "step": pb.StepRequest(
                    actions=pb.Tensor(dtype=pb.DTYPE_FLOAT32, shape=[2, 6], data=b"\0" * 7)
                )
            }
        ],
        "INVALID_ARGUMENT",
        "needs 48 bytes, got 7",
    ),
    (
        "unknown scenario",
        [{"reset": pb.ResetRequest(envs=[pb.EnvReset(scenario="fog")] * 2)}],
        "INVALID_ARGUMENT",
        "unknown scenario 'fog'",
    ),
    (
        "bad options",
        [{"reset": pb.ResetRequest(envs=[pb.EnvReset(options_json="{")] * 2)}],
        "INVALID_ARGUMENT",
        "not JSON",
    ),
    (
        "refused option",
        [{"reset": pb.ResetRequest(envs=[pb.EnvReset(options_json='{"speed": 1}')] * 2)}],
        "INVALID_ARGUMENT",
        r"unknown reset option\(s\) \['speed'\]",
    ),
    (
        "wrong env count",
        [{"reset": pb.ResetRequest(envs=[pb.EnvReset()] * 3)}],
        "INVALID_ARGUMENT",
        "reset lists 3 envs; this worker has 2",
    ),
    ("empty request", [{}], "INVALID_ARGUMENT", "neither a reset nor a step"),
]


@pytest.mark.parametrize(
    ("name", "requests", "code", "message"), BAD_REQUESTS, ids=[b[0] for b in BAD_REQUESTS]
)
def test_bad_input_statuses_then_a_good_session(worker, name, requests, code, message):
    address, _ = worker(MOCK_ID, 2)
    first = [reset_request([0, 1])] if "step" in requests[0] else []
    with pytest.raises(grpc.RpcError) as error:
        run_session(address, first + requests)
    assert error.value.code().name == code
    assert pytest.importorskip("re").search(message, error.value.details()), error.value.details()
    assert_session_works(address, 2)


def test_step_before_reset_is_a_failed_precondition(worker):
    address, _ = worker(MOCK_ID, 2)
    with pytest.raises(grpc.RpcError) as error:
        run_session(address, [step_request(np.zeros((2, 6), np.float32))])
    assert error.value.code() == grpc.StatusCode.FAILED_PRECONDITION
    assert "step before reset" in error.value.details()
    assert_session_works(address, 2)


def test_oversized_message_is_refused(worker):
    address, _ = worker(MOCK_ID, 2)
    huge = pb.EnvReset(options_json=json.dumps({"pad": "x" * (MAX_MESSAGE_BYTES + 10)}))
    with pytest.raises(grpc.RpcError) as error:
        run_session(address, [{"reset": pb.ResetRequest(envs=[huge, huge])}])
    assert error.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert "larger than max" in error.value.details()
    assert_session_works(address, 2)


def test_env_failure_is_reported_and_the_env_reset(worker):
    address, _ = worker(MOCK_ID, 2, fail_at_step=3)
    remote = RemoteVectorEnv(address)
    try:
        remote.reset(seed=0)
        for step in range(1, 6):
            _, rewards, _, truncated, infos = remote.step(np.full((2, 6), 0.5, np.float32))
            if step == 3:
                assert set(infos["failures"]) == {0, 1}
                assert "mock failure injected at step 3" in infos["failures"][0]
                assert truncated.all() and (rewards == 0).all()
                np.testing.assert_array_equal(infos["step"], [0, 0])  # reset
            else:
                assert "failures" not in infos
    finally:
        remote.close()


def test_second_learner_is_refused_clearly(worker):
    address, _ = worker(MOCK_ID, 2)
    first = RemoteVectorEnv(address)
    first.reset(seed=0)
    second = RemoteVectorEnv(address)
    with pytest.raises(RemoteEnvError) as error:
        second.reset(seed=0)
    assert error.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert "already serves a Session" in str(error.value)
    second.close()
    first.step(np.full((2, 6), 0.5, np.float32))  # the first is unaffected
    first.close()
    time.sleep(0.2)
    third = RemoteVectorEnv(address)
    third.reset(seed=0)  # and the worker is free again
    third.close()


VANISHING_CLIENT = """
import os, sys, numpy as np
from envserver.remote import RemoteVectorEnv
envs = RemoteVectorEnv(sys.argv[1])
envs.reset(seed=0)
for _ in range(3):
    envs.step(np.full((2, 6), 0.5, np.float32))
print("mid-episode", flush=True)
os.kill(os.getpid(), 9)
"""


def health_status(address, service=""):
    channel = grpc.insecure_channel(address)
    with channel:
        stub = health_pb2_grpc.HealthStub(channel)
        request = health_pb2.HealthCheckRequest(service=service)
        return stub.Check(request, timeout=RPC_TIMEOUT).status


def test_client_that_vanishes_leaves_the_worker_healthy(worker):
    address, _ = worker(MOCK_ID, 2)
    result = subprocess.run(
        [sys.executable, "-c", VANISHING_CLIENT, address],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == -9 and "mid-episode" in result.stdout, result.stderr
    assert health_status(address) == health_pb2.HealthCheckResponse.SERVING
    deadline = time.monotonic() + 10
    while True:  # the worker notices the dead stream and frees the Session
        try:
            assert_session_works(address, 2)
            break
        except grpc.RpcError as error:
            assert error.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
            assert time.monotonic() < deadline, "the vanished client's Session was never freed"
            time.sleep(0.2)


def start_worker_process(*args):
    process = subprocess.Popen(
        [sys.executable, "-m", "envserver", "serve", "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = process.stdout.readline()
    assert line.startswith("listening on 127.0.0.1:"), process.stderr.read()
    return process, line.split()[-1]


def test_worker_process_health_and_sigterm_exit(tmp_path):
    process, address = start_worker_process("--env", MOCK_ID, "--num-envs", "2")
    try:
        assert health_status(address) == health_pb2.HealthCheckResponse.SERVING
        assert (
            health_status(address, "vacm.env.v1.EnvService")
            == health_pb2.HealthCheckResponse.SERVING
        )
        remote = RemoteVectorEnv(address)
        remote.reset(seed=0)
        remote.step(np.full((2, 6), 0.5, np.float32))  # a Session open mid-episode
        started = time.monotonic()
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=5) == 0
        assert time.monotonic() - started < 5
        stderr = process.stderr.read()
        assert "session started" in stderr and "session ended" in stderr and "stopped" in stderr
        with pytest.raises(RemoteEnvError):
            remote.step(np.full((2, 6), 0.5, np.float32))
        remote.close()
    finally:
        if process.poll() is None:
            process.kill()


def test_worker_process_sigint_and_cli_options():
    process, address = start_worker_process(
        "--env",
        VALVE_SCREW_ID,
        "--num-envs",
        "1",
        "--scenario",
        "object_change",
        "-o",
        "action_mode=robel",
    )
    try:
        remote = RemoteVectorEnv(address)
        assert remote.single_action_space.shape == (9,)
        assert remote.spec_message.default_scenario == "object_change"
        remote.close()
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=5) == 0
    finally:
        if process.poll() is None:
            process.kill()


def test_cli_rejects_unknown_env():
    result = subprocess.run(
        [sys.executable, "-m", "envserver", "serve", "--env", "vacm/Nope-v0", "--port", "0"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ},
    )
    assert result.returncode != 0
    assert "Nope" in result.stderr


def test_generated_stubs_match_the_proto():
    """scripts/protogen.py (a developer tool outside the package) regenerates the stubs
    into a scratch folder: the checked-in ones must be identical."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scripts" / "protogen.py"
    spec = importlib.util.spec_from_file_location("protogen", path)
    protogen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(protogen)
    assert protogen.stale_files() == []


def test_remote_vector_env_checks(worker):
    """Gymnasium's checks that apply to a vector env: spaces hold what is returned,
    seeding is deterministic, returned data is not reused, autoreset as declared."""
    from gymnasium.utils.env_checker import data_equivalence

    address, _ = worker(MOCK_ID, 3, episode_steps=4)
    envs = RemoteVectorEnv(address)
    try:
        assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
        assert envs.observation_space == gym.vector.utils.batch_space(
            envs.single_observation_space, 3
        )
        first, _ = envs.reset(seed=11)
        assert envs.observation_space.contains(first)
        again, _ = envs.reset(seed=11)
        assert data_equivalence(first, again)
        envs.action_space.seed(0)
        previous = None
        for step in range(1, 9):
            observations, rewards, terminated, truncated, infos = envs.step(
                envs.action_space.sample()
            )
            assert envs.observation_space.contains(observations)
            assert rewards.shape == (3,) and rewards.dtype == np.float32
            assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
            assert truncated.all() == (step % 4 == 0)
            if step % 4 == 0:
                assert infos["_final_obs"].all()
                assert all(envs.single_observation_space.contains(o) for o in infos["final_obs"])
                # As gymnasium's SAME_STEP: the info of the reset that followed, and the
                # ended step's in final_info.
                assert infos["_step"].all()
                np.testing.assert_array_equal(infos["step"], [0, 0, 0])
                np.testing.assert_array_equal(infos["final_info"]["step"], [4, 4, 4])
            if previous is not None:
                assert observations["image"] is not previous["image"]
            previous = observations
    finally:
        envs.close()


def malformed_requests(rng: np.random.Generator):
    """One malformed Session request of a kind drawn from ``rng`` (the requests after the
    reset), with a pattern its refusal must match."""
    dims = [2**62, 2**31, 2**63 - 1, 0, 1, 2, 6, 10**6]

    def step(shape, data=b"", dtype=pb.DTYPE_FLOAT32):
        tensor = pb.Tensor(dtype=dtype, shape=[int(d) for d in shape], data=data)
        return [{"step": pb.StepRequest(actions=tensor)}]

    def reset(count=2, **fields):
        return [{"reset": pb.ResetRequest(envs=[pb.EnvReset(**fields)] * count)}]

    def junk_json():
        return rng.bytes(40).hex()[: int(rng.integers(1, 80))]

    kinds = [
        lambda: (step([rng.choice(dims), 4]), "bytes|shape"),
        lambda: (
            step(rng.choice(dims, size=int(rng.integers(1, 5))), rng.bytes(int(rng.integers(64)))),
            "bytes|shape",
        ),
        lambda: (step([1] * 20), "dimensions"),
        lambda: (step([2, 6], dtype=int(rng.integers(7, 1000))), "dtype"),
        lambda: ([step_request(rng.normal(size=(2, 6)))], "dtype"),
        lambda: ([step_request(np.full((2, 6), np.nan, np.float32))], "NaN"),
        lambda: ([step_request(np.zeros((int(rng.integers(3, 9)), 6), np.float32))], "shape"),
        lambda: (reset(seed=-int(rng.integers(1, 2**62))), "seed"),
        lambda: (reset(options_json="[" * int(rng.integers(5_000, 60_000))), "nests too deeply"),
        lambda: (reset(options_json="{" * 70_000), "characters; at most"),
        lambda: (reset(options_json=junk_json()), "not JSON|JSON object"),
        lambda: (reset(scenario="x" * int(rng.integers(100, 200_000))), "unknown scenario"),
        lambda: (reset(count=int(rng.integers(3, 50))), "reset lists"),
        lambda: ([{}], "neither a reset nor a step"),
    ]
    return kinds[int(rng.integers(len(kinds)))]()


def test_fuzzed_bad_requests_get_short_named_statuses_and_the_worker_serves_on(worker):
    """A few hundred malformed requests of every kind: never UNKNOWN, each refusal short and
    naming the problem; afterwards the worker serves a correct reset and step."""
    address, _ = worker(MOCK_ID, 2)
    rng = np.random.default_rng(2026)
    channel, stub = stub_for(address)
    with channel:
        for case in range(300):
            requests, words = malformed_requests(rng)
            session = [reset_request([0, 1]), *requests]
            ids = [pb.SessionRequest(id=i, **r) for i, r in enumerate(session)]
            with pytest.raises(grpc.RpcError) as error:
                list(stub.Session(iter(ids), timeout=RPC_TIMEOUT))
            code, details = error.value.code(), error.value.details() or ""
            assert code not in (grpc.StatusCode.UNKNOWN, grpc.StatusCode.INTERNAL), (case, details)
            assert len(details) < 400, (case, len(details))

            assert re.search(words, details), (case, words, details)
    # Raw garbage on the port: the server drops the connection and goes on.
    host, port = address.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=5) as raw:
        raw.sendall(rng.bytes(4096))
    assert_session_works(address, 2)


def stop_every_thread(pid: int, within_s: float = 10.0) -> None:
    """SIGSTOP, then wait until every thread is stopped: the kernel stops the other threads
    only once the one it woke has run, and on a busy machine a poller thread can answer a
    request in between."""
    os.kill(pid, signal.SIGSTOP)
    deadline = time.monotonic() + within_s
    while True:
        states = []
        for task in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{task}/stat") as stat:
                    states.append(stat.read().rsplit(")", 1)[1].split()[0])
            except OSError:  # a thread that ended meanwhile
                pass
        if states and all(state in "tT" for state in states):
            return
        assert time.monotonic() < deadline, f"worker {pid} not stopped: thread states {states}"
        time.sleep(0.01)


def test_a_frozen_worker_raises_within_the_deadline_and_is_used_again(tmp_path):
    """SIGSTOP: step() raises, naming the worker, within the call's deadline; after SIGCONT
    the next reset opens a new Session and the envs serve again."""
    process, address = start_worker_process("--env", MOCK_ID, "--num-envs", "2")
    remote = RemoteVectorEnv(address, timeout=3)
    try:
        remote.reset(seed=0)
        stop_every_thread(process.pid)
        started = time.monotonic()
        with pytest.raises(RemoteEnvError) as error:
            remote.step(np.full((2, 6), 0.5, np.float32))
        assert time.monotonic() - started < 3 + 2
        assert address in str(error.value) and "within 3 s" in str(error.value)
        process.send_signal(signal.SIGCONT)
        # The worker notices the abandoned Session once it runs again: poll until it serves.
        deadline = time.monotonic() + 20
        while True:
            try:
                remote.reset(seed=0)
                break
            except RemoteEnvError as busy:
                assert time.monotonic() < deadline, busy
                time.sleep(0.2)
        _, rewards, *_ = remote.step(np.full((2, 6), 0.5, np.float32))
        assert rewards.shape == (2,)
    finally:
        process.send_signal(signal.SIGCONT)
        remote.close()
        process.kill()
        process.wait(timeout=5)


def test_after_an_error_the_client_opens_a_new_session(worker):
    address, _ = worker(MOCK_ID, 2)
    remote = RemoteVectorEnv(address)
    try:
        remote.reset(seed=0)
        with pytest.raises(RemoteEnvError, match="NaN"):
            remote.step(np.full((2, 6), np.nan, np.float32))
        # Not the first error again: a new Session, which must start with a reset.
        with pytest.raises(RemoteEnvError, match="step before reset"):
            remote.step(np.full((2, 6), 0.5, np.float32))
        remote.reset(seed=0)
        _, rewards, *_ = remote.step(np.full((2, 6), 0.5, np.float32))
        assert rewards.shape == (2,)
        with pytest.raises(TypeError, match=r'options\["scenario"\] must be a string'):
            remote.reset(options={"scenario": ["base"]})
    finally:
        remote.close()
