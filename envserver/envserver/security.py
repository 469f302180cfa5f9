"""A worker reached over an untrusted network: a shared token and TLS, both off by default.

The settings are environment variables, read here and nowhere else (secrets stay out of
command lines, compose files and run configs):

Worker (``python -m envserver serve``):

- ``VACM_ENV_TOKEN``: every EnvService call must carry ``authorization: Bearer TOKEN``;
  others are refused with ``UNAUTHENTICATED``. The health service answers without it (it
  says only SERVING or not), so that container probes need no secret.
- ``VACM_TLS_CERT`` and ``VACM_TLS_KEY``: PEM files of the worker's certificate (chain)
  and key; when both are set the worker serves TLS only.

Client (the learner, ``python -m envserver health``, ``envserver.remote``):

- ``VACM_ENV_TOKEN``: the token to send.
- ``VACM_ENV_TLS_CA``: PEM file of the CA that signed the workers' certificates; when set,
  connections are TLS and verify the worker against it.
- ``VACM_ENV_TLS_DOMAIN``: the name in the certificates, when it is not the host dialled.
"""

from __future__ import annotations

import hmac
import os
from dataclasses import dataclass
from pathlib import Path

import grpc

HEALTH_SERVICE_PREFIX = "/grpc.health.v1.Health/"


def _var(name: str) -> str | None:
    value = os.environ.get(name, "")
    return value or None


def _read(variable: str, path: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as error:
        raise ValueError(f"{variable}={path}: cannot read it: {error.strerror}") from error


@dataclass(frozen=True)
class ServerSecurity:
    token: str | None = None
    tls_cert_pem: bytes | None = None
    tls_key_pem: bytes | None = None

    @classmethod
    def from_env(cls) -> ServerSecurity:
        cert, key = _var("VACM_TLS_CERT"), _var("VACM_TLS_KEY")
        if (cert is None) != (key is None):
            raise ValueError("VACM_TLS_CERT and VACM_TLS_KEY must be set together")
        return cls(
            token=_var("VACM_ENV_TOKEN"),
            tls_cert_pem=_read("VACM_TLS_CERT", cert) if cert else None,
            tls_key_pem=_read("VACM_TLS_KEY", key) if key else None,
        )

    def interceptors(self) -> list[grpc.ServerInterceptor]:
        return [TokenInterceptor(self.token)] if self.token else []

    def add_port(self, server: grpc.Server, address: str) -> int:
        if self.tls_cert_pem is None:
            return server.add_insecure_port(address)
        credentials = grpc.ssl_server_credentials([(self.tls_key_pem, self.tls_cert_pem)])
        return server.add_secure_port(address, credentials)

    def describe(self) -> str:
        parts = ["token" if self.token else "no token", "TLS" if self.tls_cert_pem else "no TLS"]
        return ", ".join(parts)


@dataclass(frozen=True)
class ClientSecurity:
    token: str | None = None
    tls_ca_pem: bytes | None = None
    tls_domain: str | None = None

    @classmethod
    def from_env(cls) -> ClientSecurity:
        ca = _var("VACM_ENV_TLS_CA")
        return cls(
            token=_var("VACM_ENV_TOKEN"),
            tls_ca_pem=_read("VACM_ENV_TLS_CA", ca) if ca else None,
            tls_domain=_var("VACM_ENV_TLS_DOMAIN"),
        )

    def channel(self, address: str, options: list | tuple = ()) -> grpc.Channel:
        options = list(options)
        if self.tls_ca_pem is None:
            return grpc.insecure_channel(address, options=options)
        if self.tls_domain:
            options.append(("grpc.ssl_target_name_override", self.tls_domain))
        credentials = grpc.ssl_channel_credentials(root_certificates=self.tls_ca_pem)
        return grpc.secure_channel(address, credentials, options=options)

    def metadata(self) -> tuple[tuple[str, str], ...]:
        return (("authorization", f"Bearer {self.token}"),) if self.token else ()


def _refusal(handler: grpc.RpcMethodHandler, message: str) -> grpc.RpcMethodHandler:
    """A handler of the same shape as ``handler`` that refuses the call."""

    def refuse(request, context):
        context.abort(grpc.StatusCode.UNAUTHENTICATED, message)

    if handler.request_streaming and handler.response_streaming:
        return grpc.stream_stream_rpc_method_handler(refuse)
    if handler.request_streaming:
        return grpc.stream_unary_rpc_method_handler(refuse)
    if handler.response_streaming:
        return grpc.unary_stream_rpc_method_handler(refuse)
    return grpc.unary_unary_rpc_method_handler(refuse)


class TokenInterceptor(grpc.ServerInterceptor):
    """Refuses every call but health checks whose ``authorization`` is not the token."""

    def __init__(self, token: str) -> None:
        self._expected = f"Bearer {token}".encode()

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None or handler_call_details.method.startswith(HEALTH_SERVICE_PREFIX):
            return handler
        given = dict(handler_call_details.invocation_metadata or ()).get("authorization", "")
        if hmac.compare_digest(str(given).encode(), self._expected):
            return handler
        reason = "missing" if not given else "wrong"
        return _refusal(handler, f"{reason} token: set VACM_ENV_TOKEN to the worker's token")
