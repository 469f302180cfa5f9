"""A running env worker as a gymnasium vector env, for any gymnasium learner.

    from envserver.remote import RemoteVectorEnv
    envs = RemoteVectorEnv("127.0.0.1:50051")   # K envs of the worker, one Session
    observations, infos = envs.reset(seed=0)
    observations, rewards, terminations, truncations, infos = envs.step(actions)

Autoreset is gymnasium's ``SAME_STEP`` mode, as the worker does it (see the proto): an env
whose episode ended is already reset in the returned observations, and its last observation
is in ``infos["final_obs"][i]`` (with ``infos["_final_obs"][i]`` True). The info scalars of
the step that ended an episode are in ``infos["final_info"][key][i]``, and, as gymnasium
does, ``infos[key][i]`` holds the info of the reset that followed (the new episode's).

Every call has a deadline (``timeout`` seconds, the same for each) and the channel sends
keepalive pings, so a worker that hangs or vanishes raises a ``RemoteEnvError`` naming its
address instead of blocking forever. An error ends the Session; the next call opens a new
one (a ``step`` then says that the envs must be reset first).
"""

from __future__ import annotations

import json
import queue
import threading
from typing import Any

import grpc
import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from envserver.security import ClientSecurity
from envserver.tensors import from_tensor, numpy_dtype, to_tensor
from vacm.env.v1 import env_service_pb2 as pb
from vacm.env.v1 import env_service_pb2_grpc as pb_grpc

_END = object()


class RemoteEnvError(RuntimeError):
    """The worker ended the Session with an error status (or could not be reached)."""

    def __init__(self, code: grpc.StatusCode | None, message: str) -> None:
        super().__init__(f"{code.name if code else 'UNKNOWN'}: {message}")
        self.code = code


# Pings every 10 s, a worker that answers none within 5 s is gone (the server allows
# pings that often: service.make_server).
KEEPALIVE_OPTIONS = [
    ("grpc.keepalive_time_ms", 10_000),
    ("grpc.keepalive_timeout_ms", 5_000),
    ("grpc.keepalive_permit_without_calls", 1),
    ("grpc.http2.max_pings_without_data", 0),
]


class _Session:
    """One Session stream: requests go in through a queue, a daemon thread reads the
    responses into another, so a wait for an answer can time out (and Ctrl-C can end it)."""

    def __init__(self, stub: pb_grpc.EnvServiceStub, metadata=()) -> None:
        self.requests: queue.Queue = queue.Queue()
        self.responses: queue.Queue = queue.Queue()
        self.call = stub.Session(iter(self.requests.get, _END), metadata=metadata)
        threading.Thread(target=self._read, daemon=True, name="remote-env-session").start()

    def _read(self) -> None:
        try:
            for response in self.call:
                self.responses.put(response)
            self.responses.put(_END)
        except grpc.RpcError as error:
            self.responses.put(error)

    def close(self) -> None:
        self.requests.put(_END)
        self.call.cancel()


def box_from_spec(spec: pb.BoxSpace) -> gym.spaces.Box:
    dtype = numpy_dtype(spec.dtype)
    return gym.spaces.Box(
        low=from_tensor(spec.low), high=from_tensor(spec.high), shape=tuple(spec.shape), dtype=dtype
    )


def observation_space_from_spec(spec: pb.Spec) -> gym.Space:
    entries = [(e.name, box_from_spec(e.space)) for e in spec.observation]
    if len(entries) == 1 and entries[0][0] == "":
        return entries[0][1]
    return gym.spaces.Dict(dict(entries))


class RemoteVectorEnv(VectorEnv):
    """The K envs of one worker, over one gRPC Session."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, address: str, timeout: float = 60.0) -> None:
        self.address = address
        self.timeout = timeout
        # A token and TLS when the environment asks for them (envserver.security).
        security = ClientSecurity.from_env()
        self._metadata = security.metadata()
        self._channel = security.channel(
            address,
            options=[("grpc.max_receive_message_length", 256 * 2**20), *KEEPALIVE_OPTIONS],
        )
        self._stub = pb_grpc.EnvServiceStub(self._channel)
        try:
            self.spec_message = self._stub.GetSpec(
                pb.GetSpecRequest(), timeout=timeout, metadata=self._metadata
            )
        except grpc.RpcError as error:
            self._channel.close()
            raise RemoteEnvError(error.code(), f"GetSpec at {address}: {error.details()}") from None
        spec = self.spec_message
        self.num_envs = spec.num_envs
        self.single_observation_space = observation_space_from_spec(spec)
        self.single_action_space = box_from_spec(spec.action)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.scenarios = tuple(spec.scenarios)
        self._names = [e.name for e in spec.observation]
        self._session: _Session | None = None
        self._next_id = 0

    def _end_session(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def _call(self, **request) -> pb.StepResult:
        if self._session is None:
            self._session = _Session(self._stub, self._metadata)
        request_id = self._next_id
        self._next_id += 1
        self._session.requests.put(pb.SessionRequest(id=request_id, **request))
        try:
            response = self._session.responses.get(timeout=self.timeout)
        except queue.Empty:
            self._end_session()
            raise RemoteEnvError(
                grpc.StatusCode.DEADLINE_EXCEEDED,
                f"the worker at {self.address} did not answer request {request_id} within "
                f"{self.timeout:g} s",
            ) from None
        except BaseException:  # Ctrl-C: leave no stream behind that keeps the process
            self._end_session()
            raise
        if isinstance(response, grpc.RpcError):
            self._end_session()
            raise RemoteEnvError(response.code(), f"{self.address}: {response.details()}")
        if response is _END:
            self._end_session()
            raise RemoteEnvError(None, f"the worker at {self.address} ended the Session")
        if response.id != request_id:
            self._end_session()
            raise RemoteEnvError(None, f"response {response.id} answers no request {request_id}")
        return response.result

    def _observations(self, tensors) -> Any:
        arrays = {t.name: np.array(from_tensor(t.tensor)) for t in tensors}
        return arrays[""] if self._names == [""] else {n: arrays[n] for n in self._names}

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """``seed``: an int (env i gets seed + i, as gymnasium's vector envs do), a list of K,
        or None. ``options``: ``{"scenario": S, ...}`` for every env."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        options = dict(options or {})
        scenario = options.pop("scenario", "")
        if not isinstance(scenario, str):
            raise TypeError(
                f'options["scenario"] must be a string, one of {list(self.scenarios)}; got '
                f"{type(scenario).__name__} {scenario!r:.60}"
            )
        extra = json.dumps(options) if options else ""
        envs = [
            pb.EnvReset(seed=s, scenario=scenario, options_json=extra)
            if s is not None
            else pb.EnvReset(scenario=scenario, options_json=extra)
            for s in seeds
        ]
        result = self._call(reset=pb.ResetRequest(envs=envs))
        return self._observations(result.observation), self._infos(result)

    def step(self, actions):
        actions = np.asarray(actions, dtype=self.single_action_space.dtype)
        result = self._call(step=pb.StepRequest(actions=to_tensor(actions)))
        observations = self._observations(result.observation)
        rewards = np.array(from_tensor(result.reward))
        terminated = np.array(from_tensor(result.terminated))
        truncated = np.array(from_tensor(result.truncated))
        return observations, rewards, terminated, truncated, self._infos(result)

    def _infos(self, result: pb.StepResult) -> dict[str, Any]:
        infos: dict[str, Any] = {}
        scalars = {t.name: np.array(from_tensor(t.tensor)) for t in result.info}
        for key, values in scalars.items():
            infos[key] = values
            infos[f"_{key}"] = ~np.isnan(values)
        if result.final_observations:
            ended = np.zeros(self.num_envs, np.bool_)
            final_obs = np.full(self.num_envs, None, dtype=object)
            reset_info = {key: np.full(self.num_envs, np.nan) for key in scalars}
            for final in result.final_observations:
                ended[final.env_index] = True
                final_obs[final.env_index] = self._observations(final.observation)
                for entry in final.reset_info:
                    if entry.name in reset_info:
                        reset_info[entry.name][final.env_index] = from_tensor(entry.tensor)
            infos["final_obs"], infos["_final_obs"] = final_obs, ended
            # As gymnasium's vector envs: batched arrays, masked to the envs that ended.
            final_info: dict[str, Any] = {}
            for key, values in scalars.items():
                final_info[key] = np.where(ended, values, 0.0)
                final_info[f"_{key}"] = ended & ~np.isnan(values)
            infos["final_info"], infos["_final_info"] = final_info, ended
            # An env that just ended shows the info of the reset that followed.
            for key in scalars:
                infos[key] = np.where(ended, reset_info[key], infos[key])
                infos[f"_{key}"] = ~np.isnan(infos[key])
        if result.failures:
            infos["failures"] = {f.env_index: f.message for f in result.failures}
        return infos

    def close_extras(self, **kwargs) -> None:
        self._end_session()
        self._channel.close()
