"""A running env worker as a gymnasium vector env, for any gymnasium learner.

    from envserver.remote import RemoteVectorEnv
    envs = RemoteVectorEnv("127.0.0.1:50051")   # K envs of the worker, one Session
    observations, infos = envs.reset(seed=0)
    observations, rewards, terminations, truncations, infos = envs.step(actions)

Autoreset is gymnasium's ``SAME_STEP`` mode, as the worker does it (see the proto): an env
whose episode ended is already reset in the returned observations, and its last observation
is in ``infos["final_obs"][i]`` (with ``infos["_final_obs"][i]`` True). The info scalars of
the step that ended an episode are in ``infos["final_info"][key][i]``; the worker sends no
info of the reset that followed, so ``infos["_" + key][i]`` is False there.
"""

from __future__ import annotations

import json
import queue
from typing import Any

import grpc
import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from envserver.tensors import from_tensor, numpy_dtype, to_tensor
from vacm.env.v1 import env_service_pb2 as pb
from vacm.env.v1 import env_service_pb2_grpc as pb_grpc

_END = object()


class RemoteEnvError(RuntimeError):
    """The worker ended the Session with an error status (or could not be reached)."""

    def __init__(self, code: grpc.StatusCode | None, message: str) -> None:
        super().__init__(f"{code.name if code else 'UNKNOWN'}: {message}")
        self.code = code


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
        self._channel = grpc.insecure_channel(
            address, options=[("grpc.max_receive_message_length", 256 * 2**20)]
        )
        self._stub = pb_grpc.EnvServiceStub(self._channel)
        try:
            self.spec_message = self._stub.GetSpec(pb.GetSpecRequest(), timeout=timeout)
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
        self._requests: queue.Queue = queue.Queue()
        self._responses = self._stub.Session(iter(self._requests.get, _END))
        self._next_id = 0

    def _call(self, **request) -> pb.StepResult:
        request_id = self._next_id
        self._next_id += 1
        self._requests.put(pb.SessionRequest(id=request_id, **request))
        try:
            response = next(self._responses)
        except grpc.RpcError as error:
            raise RemoteEnvError(error.code(), error.details()) from None
        except StopIteration:
            raise RemoteEnvError(None, "the worker ended the Session") from None
        if response.id != request_id:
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
            for final in result.final_observations:
                ended[final.env_index] = True
                final_obs[final.env_index] = self._observations(final.observation)
            infos["final_obs"], infos["_final_obs"] = final_obs, ended
            # As gymnasium's vector envs: batched arrays, masked to the envs that ended.
            final_info: dict[str, Any] = {}
            for key, values in scalars.items():
                final_info[key] = np.where(ended, values, 0.0)
                final_info[f"_{key}"] = ended & ~np.isnan(values)
            infos["final_info"], infos["_final_info"] = final_info, ended
            # The worker does not send the reset's info of an env that just ended: its
            # entries are masked out (gymnasium would show the reset info there).
            for key in scalars:
                infos[key] = np.where(ended, np.nan, infos[key])
                infos[f"_{key}"] = infos[f"_{key}"] & ~ended
        if result.failures:
            infos["failures"] = {f.env_index: f.message for f in result.failures}
        return infos

    def close_extras(self, **kwargs) -> None:
        self._requests.put(_END)
        self._channel.close()
