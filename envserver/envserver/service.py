"""The env worker: a grpcio ``EnvService`` over K gymnasium envs of one id, plus health.

The contract (messages, autoreset rule, error statuses) is ``proto/vacm/env/v1/
env_service.proto``. Run it with ``python -m envserver serve`` (see :func:`serve`).
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from concurrent import futures
from typing import Any

import grpc
import gymnasium as gym
import numpy as np
from grpc_health.v1 import health, health_pb2, health_pb2_grpc

import envserver
from envserver.info_keys import EXECUTED_ACTION
from envserver.security import ServerSecurity
from envserver.tensors import TensorError, from_tensor, proto_dtype, to_tensor
from envserver.wrappers import make_env
from vacm.env.v1 import env_service_pb2 as pb
from vacm.env.v1 import env_service_pb2_grpc as pb_grpc

log = logging.getLogger("envserver.service")

SERVICE_NAME = "vacm.env.v1.EnvService"
MAX_MESSAGE_BYTES = 4 * 2**20  # requests larger than this are refused by gRPC itself
MAX_RESPONSE_BYTES = 256 * 2**20
SHUTDOWN_GRACE_S = 2.0  # open Sessions get this long to end before they are cancelled


class SpaceError(ValueError):
    """An env whose spaces the service cannot carry (only Box and Dict-of-Box)."""


def _box_spec(space: gym.spaces.Box) -> pb.BoxSpace:
    return pb.BoxSpace(
        shape=list(space.shape),
        dtype=proto_dtype(space.dtype),
        low=to_tensor(np.asarray(space.low, dtype=space.dtype)),
        high=to_tensor(np.asarray(space.high, dtype=space.dtype)),
    )


def observation_entries(space: gym.Space) -> list[tuple[str, gym.spaces.Box]]:
    """The named Boxes of an observation space: a Dict's entries, or one Box named ''."""
    if isinstance(space, gym.spaces.Box):
        return [("", space)]
    if isinstance(space, gym.spaces.Dict) and all(
        isinstance(s, gym.spaces.Box) for s in space.spaces.values()
    ):
        return list(space.spaces.items())
    raise SpaceError(f"observation space {space} is neither a Box nor a Dict of Boxes")


MAX_ECHO = 60  # characters of a client's string quoted back in an error message
MAX_OPTIONS_JSON = 64 * 1024  # bytes of one env's reset options


def _quoted(text: str) -> str:
    """``text`` as an error message quotes it, cut to MAX_ECHO characters: a message must
    stay far below gRPC's metadata limit whatever the client sent."""
    if len(text) <= MAX_ECHO:
        return repr(text)
    return f"{text[:MAX_ECHO]!r}... ({len(text)} characters)"


def _short(text: str, limit: int = 200) -> str:
    """A message of ours that may carry a client's input (an env's refusal), cut short."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _executed_action(info: dict[str, Any], shape: tuple[int, ...]) -> np.ndarray:
    value = np.asarray(info[EXECUTED_ACTION], dtype=np.float32)
    if value.shape != shape:
        raise ValueError(f'info["{EXECUTED_ACTION}"] has shape {value.shape}, the action {shape}')
    if not np.all(np.isfinite(value)):
        raise ValueError(f'info["{EXECUTED_ACTION}"] is not finite: {value.tolist()}')
    return value


def _scalar_info(info: dict[str, Any]) -> dict[str, float]:
    return {
        key: float(value)
        for key, value in info.items()
        if isinstance(value, bool | int | float | np.number | np.bool_)
    }


def _training_reset_options(metadata: dict[str, Any]) -> dict[str, Any]:
    """The env's declared training reset options (``metadata["training_reset_options"]``),
    SpaceError where they are not a JSON object with string keys."""
    options = metadata.get("training_reset_options") or {}
    try:
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise TypeError("not a dict with string keys")
        json.dumps(options)
    except (TypeError, ValueError) as error:
        raise SpaceError(
            f"metadata training_reset_options {options!r} is not a JSON object: {error}"
        ) from None
    return dict(options)


class SessionAbort(Exception):
    """Ends a Session with a gRPC status."""

    def __init__(self, code: grpc.StatusCode, message: str) -> None:
        super().__init__(message)
        self.code = code


class EnvService(pb_grpc.EnvServiceServicer):
    """K envs of one gymnasium id, driven in lockstep by one Session at a time."""

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        env_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        # Every env call runs on this one thread: an OpenGL context can be current in one
        # thread only, and gRPC serves each Session from whichever pool thread is free.
        self._env_thread = futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="envs")
        self.envs = self._on_env_thread(
            lambda: [make_env(env_id, self.env_kwargs) for _ in range(num_envs)]
        )
        # Each env's reset options from its last reset: an autoreset (and the reset after a
        # failure) uses them again, so an option asked for at a reset holds for every episode
        # until the next reset (the contract's autoreset rule).
        self.reset_options: list[dict[str, Any] | None] = [None] * num_envs
        first = self.envs[0]
        self.observation = observation_entries(first.observation_space)
        if not isinstance(first.action_space, gym.spaces.Box):
            raise SpaceError(f"action space {first.action_space} is not a Box")
        # A float action space is served as float32 whatever the env's own float type
        # (DMC's, through shimmy, is float64): learners send float32, cast back per step.
        self.env_action_dtype = first.action_space.dtype
        self.action_space = first.action_space
        if (
            np.issubdtype(self.env_action_dtype, np.floating)
            and self.env_action_dtype != np.float32
        ):
            space = first.action_space
            self.action_space = gym.spaces.Box(
                space.low.astype(np.float32), space.high.astype(np.float32), space.shape, np.float32
            )
        self.scenarios = tuple(first.unwrapped.metadata.get("scenarios", ()))
        self.default_scenario = getattr(first.unwrapped, "scenario", "")
        # Info keys: the numeric scalars of a reset's info. This probe reset also proves
        # that the env works before the worker says it is serving.
        _, info = self._on_env_thread(first.reset, seed=0)
        self.info_keys = sorted(_scalar_info(info))
        # The env's privileged state (for an asymmetric critic): its own to declare.
        self.critic_info_keys = list(first.unwrapped.metadata.get("critic_info_keys", ()))
        undeclared = [key for key in self.critic_info_keys if key not in self.info_keys]
        if undeclared:
            raise SpaceError(
                f"critic_info_keys {undeclared} are not numeric scalars of the env's info "
                f"(it has {self.info_keys})"
            )
        self.training_reset_options = _training_reset_options(first.unwrapped.metadata)
        self._session_lock = threading.Lock()
        self._env_lock = threading.Lock()
        self._shutting_down = threading.Event()
        self._session_peer: str | None = None
        self._closed = False

    def _on_env_thread(self, function, *args, **kwargs):
        return self._env_thread.submit(function, *args, **kwargs).result()

    # -- spec ------------------------------------------------------------------------------

    def spec(self) -> pb.Spec:
        limit = self.envs[0].spec.max_episode_steps if self.envs[0].spec else None
        limit = limit or getattr(self.envs[0].unwrapped, "episode_steps", 0)
        # With action_repeat, a served step is that many of the env's own.
        repeat = int(self.env_kwargs.get("action_repeat", 1))
        limit = -(-int(limit or 0) // repeat)
        return pb.Spec(
            env_id=self.env_id,
            num_envs=len(self.envs),
            observation=[
                pb.NamedBoxSpace(name=name, space=_box_spec(box)) for name, box in self.observation
            ],
            action=_box_spec(self.action_space),
            max_episode_steps=int(limit or 0),
            scenarios=list(self.scenarios),
            default_scenario=self.default_scenario or "",
            server_version=envserver.__version__,
            env_kwargs_json=json.dumps(self.env_kwargs, sort_keys=True),
            info_keys=self.info_keys,
            critic_info_keys=self.critic_info_keys,
            training_reset_options_json=json.dumps(self.training_reset_options, sort_keys=True)
            if self.training_reset_options
            else "",
        )

    def GetSpec(self, request, context):  # noqa: N802 (gRPC's method name)
        return self.spec()

    # -- session ---------------------------------------------------------------------------

    def Session(self, request_iterator, context):  # noqa: N802 (gRPC's method name)
        peer = context.peer()
        if self._shutting_down.is_set():
            context.abort(grpc.StatusCode.UNAVAILABLE, "the env worker is shutting down")
        if not self._session_lock.acquire(blocking=False):
            context.abort(
                grpc.StatusCode.RESOURCE_EXHAUSTED,
                f"this env worker already serves a Session (peer {self._session_peer}); "
                "one learner per worker: start another worker to serve another learner",
            )
        self._session_peer = peer
        started, requests, reason = time.monotonic(), 0, "client closed the stream"
        reset_done = False
        log.info("session started: peer %s", peer)
        try:
            for request in request_iterator:
                if self._shutting_down.is_set():
                    reason = "worker shutting down"
                    break
                kind = request.WhichOneof("request")
                try:
                    with self._env_lock:
                        if self._closed:
                            raise SessionAbort(grpc.StatusCode.UNAVAILABLE, "envs are closed")
                        if kind == "reset":
                            result = self._on_env_thread(self._reset, request.reset)
                            reset_done = True
                        elif kind == "step":
                            if not reset_done:
                                raise SessionAbort(
                                    grpc.StatusCode.FAILED_PRECONDITION,
                                    "step before reset: the Session's first request must be "
                                    "a reset",
                                )
                            result = self._on_env_thread(self._step, request.step)
                        else:
                            raise SessionAbort(
                                grpc.StatusCode.INVALID_ARGUMENT,
                                f"request {request.id} is neither a reset nor a step",
                            )
                except SessionAbort as abort:
                    reason = f"{abort.code.name}: {abort}"
                    log.warning("session error: peer %s: %s", peer, reason)
                    context.abort(abort.code, str(abort))
                except Exception as error:  # noqa: BLE001 (a bug here must not be UNKNOWN)
                    reason = f"INTERNAL: {type(error).__name__}: {error}"
                    log.exception("session error: peer %s", peer)
                    context.abort(
                        grpc.StatusCode.INTERNAL,
                        f"the worker failed on request {request.id}: "
                        f"{type(error).__name__}: {_short(str(error))}",
                    )
                requests += 1
                yield pb.SessionResponse(id=request.id, result=result)
            if not context.is_active():
                reason = "client went away"
        finally:
            self._session_peer = None
            self._session_lock.release()
            log.info(
                "session ended: peer %s, %d requests in %.1f s (%s)",
                peer,
                requests,
                time.monotonic() - started,
                reason,
            )

    def _reset(self, request: pb.ResetRequest) -> pb.StepResult:
        count = len(self.envs)
        entries = list(request.envs)
        if entries and len(entries) != count:
            raise SessionAbort(
                grpc.StatusCode.INVALID_ARGUMENT,
                f"reset lists {len(entries)} envs; this worker has {count} (list all, or none)",
            )
        plans = []
        for index, entry in enumerate(entries or [pb.EnvReset()] * count):
            options: dict[str, Any] = {}
            if len(entry.options_json) > MAX_OPTIONS_JSON:
                raise SessionAbort(
                    grpc.StatusCode.INVALID_ARGUMENT,
                    f"env {index}: options_json has {len(entry.options_json)} characters; "
                    f"at most {MAX_OPTIONS_JSON} are accepted",
                )
            if entry.options_json:
                try:
                    options = json.loads(entry.options_json)
                except json.JSONDecodeError as error:
                    raise SessionAbort(
                        grpc.StatusCode.INVALID_ARGUMENT,
                        f"env {index}: options_json is not JSON: {error.msg} at character "
                        f"{error.pos}",
                    ) from None
                except RecursionError:
                    raise SessionAbort(
                        grpc.StatusCode.INVALID_ARGUMENT,
                        f"env {index}: options_json nests too deeply",
                    ) from None
                if not isinstance(options, dict):
                    raise SessionAbort(
                        grpc.StatusCode.INVALID_ARGUMENT,
                        f"env {index}: options_json must be a JSON object",
                    )
            if entry.scenario:
                if entry.scenario not in self.scenarios:
                    offered = list(self.scenarios) or "none"
                    raise SessionAbort(
                        grpc.StatusCode.INVALID_ARGUMENT,
                        f"env {index}: unknown scenario {_quoted(entry.scenario)}; {self.env_id} "
                        f"offers {offered}",
                    )
                options["scenario"] = entry.scenario
            seed = entry.seed if entry.HasField("seed") else None
            if seed is not None and seed < 0:
                raise SessionAbort(
                    grpc.StatusCode.INVALID_ARGUMENT,
                    f"env {index}: seed must be a non-negative integer, got {seed}",
                )
            plans.append((seed, options or None))
        observations, infos = [], []
        for index, (env, (seed, options)) in enumerate(zip(self.envs, plans, strict=True)):
            try:
                observation, info = env.reset(seed=seed, options=options)
            except (ValueError, TypeError) as error:
                raise SessionAbort(
                    grpc.StatusCode.INVALID_ARGUMENT,
                    f"env {index}: reset refused: {_short(str(error))}",
                ) from None
            observations.append(observation)
            infos.append(info)
            self.reset_options[index] = options
        zeros = np.zeros(count, np.float32)
        no = np.zeros(count, np.bool_)
        return self._result(observations, zeros, no, no, infos, [], [])

    def _check_actions(self, request: pb.StepRequest) -> np.ndarray:
        try:
            actions = from_tensor(request.actions)
        except TensorError as error:
            raise SessionAbort(grpc.StatusCode.INVALID_ARGUMENT, f"actions: {error}") from None
        expected = (len(self.envs), *self.action_space.shape)
        if actions.dtype != self.action_space.dtype:
            raise SessionAbort(
                grpc.StatusCode.INVALID_ARGUMENT,
                f"actions have dtype {actions.dtype.name}; the action space's is "
                f"{self.action_space.dtype.name}",
            )
        if actions.shape != expected:
            raise SessionAbort(
                grpc.StatusCode.INVALID_ARGUMENT,
                f"actions have shape {actions.shape}; expected {expected} "
                f"({len(self.envs)} envs x action shape {self.action_space.shape})",
            )
        finite = np.isfinite(actions).reshape(len(self.envs), -1).all(axis=1)
        if not finite.all():
            raise SessionAbort(
                grpc.StatusCode.INVALID_ARGUMENT,
                f"actions contain NaN or infinite values for envs "
                f"{np.flatnonzero(~finite).tolist()}",
            )
        return actions

    def _step(self, request: pb.StepRequest) -> pb.StepResult:
        actions = self._check_actions(request)
        count = len(self.envs)
        rewards = np.zeros(count, np.float32)
        terminated = np.zeros(count, np.bool_)
        truncated = np.zeros(count, np.bool_)
        observations, infos, finals, failures = [], [], [], []
        executed = None  # the actions sent, with the rows the envs played otherwise
        for index, env in enumerate(self.envs):
            try:
                action = actions[index].astype(self.env_action_dtype, copy=False)
                observation, reward, term, trunc, info = env.step(action)
                if EXECUTED_ACTION in info:
                    played = _executed_action(info, actions.shape[1:])
                    if executed is None:
                        executed = actions.astype(np.float32, copy=True)
                    executed[index] = played
                if term or trunc:
                    final_observation = observation
                    observation, reset_info = env.reset(options=self.reset_options[index])
                    finals.append((index, final_observation, reset_info))
            except Exception as error:  # an env's failure must not take the worker down
                log.warning("env %d raised %r; resetting it", index, error)
                failures.append(pb.EnvFailure(env_index=index, message=repr(error)))
                observation, info = self._recover(index)
                reward, term, trunc = 0.0, False, True
            rewards[index], terminated[index], truncated[index] = reward, term, trunc
            observations.append(observation)
            infos.append(info)
        result = self._result(observations, rewards, terminated, truncated, infos, finals, failures)
        if executed is not None:
            result.executed_actions.CopyFrom(to_tensor(executed))
        return result

    def _recover(self, index: int):
        """Resets a failed env; remakes it if even the reset fails."""
        options = self.reset_options[index]
        try:
            return self.envs[index].reset(options=options)
        except Exception as error:
            log.error("env %d failed to reset (%r); making a new one", index, error)
            with_errors_closed(self.envs[index])
            self.envs[index] = make_env(self.env_id, self.env_kwargs)
            return self.envs[index].reset(options=options)

    def _result(self, observations, rewards, terminated, truncated, infos, finals, failures):
        result = pb.StepResult(
            reward=to_tensor(rewards),
            terminated=to_tensor(terminated),
            truncated=to_tensor(truncated),
            failures=failures,
        )
        for name, box in self.observation:
            stacked = np.stack([o[name] if name else o for o in observations]).astype(box.dtype)
            result.observation.append(pb.NamedTensor(name=name, tensor=to_tensor(stacked)))
        scalars = [_scalar_info(info) for info in infos]
        for key in self.info_keys:
            values = np.array([s.get(key, np.nan) for s in scalars], np.float64)
            result.info.append(pb.NamedTensor(name=key, tensor=to_tensor(values)))
        for index, observation, reset_info in finals:
            final = pb.FinalObservation(env_index=index)
            for name, box in self.observation:
                value = np.asarray(observation[name] if name else observation, dtype=box.dtype)
                final.observation.append(pb.NamedTensor(name=name, tensor=to_tensor(value)))
            reset_scalars = _scalar_info(reset_info)
            for key in self.info_keys:
                value = np.float64(reset_scalars.get(key, np.nan))
                final.reset_info.append(pb.NamedTensor(name=key, tensor=to_tensor(value)))
            result.final_observations.append(final)
        return result

    # -- lifecycle -------------------------------------------------------------------------

    def begin_shutdown(self) -> None:
        """Open Sessions end after the request in hand; new ones are refused."""
        self._shutting_down.set()

    def close(self) -> None:
        with self._env_lock:
            if self._closed:
                return
            self._closed = True
            for env in self.envs:
                self._on_env_thread(with_errors_closed, env)
        self._env_thread.shutdown()


def with_errors_closed(env) -> None:
    try:
        env.close()
    except Exception as error:  # closing is best effort
        log.warning("closing an env raised %r", error)


def make_server(
    service: EnvService, bind: str, port: int, security: ServerSecurity | None = None
) -> tuple[grpc.Server, int, health.HealthServicer]:
    """A started gRPC server with the EnvService and health; returns it and its port.
    ``security`` (a token, TLS) defaults to none."""
    security = security or ServerSecurity()
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=8, thread_name_prefix="envserver"),
        interceptors=security.interceptors(),
        options=[
            ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
            ("grpc.max_send_message_length", MAX_RESPONSE_BYTES),
            # Notice learners that vanish without closing their stream.
            ("grpc.keepalive_time_ms", 10_000),
            ("grpc.keepalive_timeout_ms", 5_000),
            ("grpc.http2.min_ping_interval_without_data_ms", 5_000),
            ("grpc.keepalive_permit_without_calls", 1),
            # Accept the clients' own keepalive pings (remote.KEEPALIVE_OPTIONS: every 10 s).
            ("grpc.http2.min_recv_ping_interval_without_data_ms", 5_000),
        ],
    )
    pb_grpc.add_EnvServiceServicer_to_server(service, server)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    bound = security.add_port(server, f"{bind}:{port}")
    if bound == 0:
        raise OSError(f"cannot bind {bind}:{port}")
    server.start()
    for name in ("", SERVICE_NAME):
        health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)
    return server, bound, health_servicer


def serve(env_id: str, num_envs: int, bind: str, port: int, env_kwargs: dict[str, Any]) -> int:
    """Runs a worker until SIGTERM or SIGINT; returns the exit status (0 on a clean stop)."""
    security = ServerSecurity.from_env()
    service = EnvService(env_id, num_envs, env_kwargs)
    server, bound, health_servicer = make_server(service, bind, port, security)
    # The one line on stdout: the learner reads the port from it.
    print(f"listening on {bind}:{bound}", flush=True)
    log.info(
        "serving %s x%d on %s:%d (%s), env kwargs %s",
        env_id,
        num_envs,
        bind,
        bound,
        security.describe(),
        env_kwargs,
    )
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda number, frame: stop.set())
    while not stop.wait(0.5):
        pass
    log.info("shutting down: finishing the request in hand")
    health_servicer.enter_graceful_shutdown()
    service.begin_shutdown()
    server.stop(grace=SHUTDOWN_GRACE_S).wait()
    service.close()
    log.info("stopped")
    return 0
