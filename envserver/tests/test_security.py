"""A worker's shared token and TLS (envserver.security), with real gRPC on loopback."""

import subprocess
import sys

import grpc
import numpy as np
import pytest

from envserver.registration import MOCK_ID
from envserver.remote import RemoteEnvError, RemoteVectorEnv
from envserver.security import ServerSecurity
from envserver.service import EnvService, make_server

TOKEN = "s3cret-token"


@pytest.fixture
def secured_worker():
    """In-process mock workers with the given security; stopped after the test."""
    started = []

    def start(security: ServerSecurity):
        service = EnvService(MOCK_ID, 2, {})
        server, port, _ = make_server(service, "127.0.0.1", 0, security)
        started.append((server, service))
        return f"127.0.0.1:{port}"

    yield start
    for server, service in started:
        service.begin_shutdown()
        server.stop(grace=0).wait()
        service.close()


def clear_client_env(monkeypatch):
    for name in ("VACM_ENV_TOKEN", "VACM_ENV_TLS_CA", "VACM_ENV_TLS_DOMAIN"):
        monkeypatch.delenv(name, raising=False)


def test_a_worker_with_a_token_refuses_calls_without_it(secured_worker, monkeypatch):
    clear_client_env(monkeypatch)
    address = secured_worker(ServerSecurity(token=TOKEN))
    with pytest.raises(RemoteEnvError) as refused:
        RemoteVectorEnv(address, timeout=10)
    assert refused.value.code == grpc.StatusCode.UNAUTHENTICATED
    assert "missing token" in str(refused.value)

    monkeypatch.setenv("VACM_ENV_TOKEN", "not-the-token")
    with pytest.raises(RemoteEnvError) as wrong:
        RemoteVectorEnv(address, timeout=10)
    assert wrong.value.code == grpc.StatusCode.UNAUTHENTICATED
    assert "wrong token" in str(wrong.value)

    monkeypatch.setenv("VACM_ENV_TOKEN", TOKEN)
    env = RemoteVectorEnv(address, timeout=10)
    try:
        observations, _ = env.reset(seed=3)
        assert observations["image"].shape == (2, 32, 32, 3)
        env.step(np.full((2, 6), 0.5, np.float32))  # the Session stream carries it too
    finally:
        env.close()


def test_the_session_stream_itself_is_refused_without_the_token(secured_worker, monkeypatch):
    """The token is checked on every method, not only on GetSpec."""
    clear_client_env(monkeypatch)
    address = secured_worker(ServerSecurity(token=TOKEN))
    from vacm.env.v1 import env_service_pb2 as pb
    from vacm.env.v1 import env_service_pb2_grpc as pb_grpc

    with grpc.insecure_channel(address) as channel:
        stub = pb_grpc.EnvServiceStub(channel)
        request = pb.SessionRequest(id=0, reset=pb.ResetRequest())
        with pytest.raises(grpc.RpcError) as refused:
            list(stub.Session(iter([request]), timeout=10))
        assert refused.value.code() == grpc.StatusCode.UNAUTHENTICATED


def test_health_answers_without_the_token(secured_worker, monkeypatch):
    clear_client_env(monkeypatch)
    address = secured_worker(ServerSecurity(token=TOKEN))
    result = subprocess.run(
        [sys.executable, "-m", "envserver", "health", address, "--timeout", "10"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0 and "SERVING" in result.stdout, result.stderr


@pytest.fixture(scope="module")
def certificate(tmp_path_factory):
    """A self-signed certificate for localhost and 127.0.0.1 (openssl), as CA and leaf."""
    folder = tmp_path_factory.mktemp("tls")
    cert, key = folder / "worker.pem", folder / "worker.key"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2"]
        + ["-keyout", str(key), "-out", str(cert), "-subj", "/CN=vacm-worker"]
        + ["-addext", "subjectAltName=DNS:vacm-worker,DNS:localhost,IP:127.0.0.1"],
        check=True,
        capture_output=True,
    )
    return cert, key


def test_tls_worker_serves_a_client_that_trusts_its_certificate(
    secured_worker, certificate, monkeypatch
):
    clear_client_env(monkeypatch)
    cert, key = certificate
    monkeypatch.setenv("VACM_TLS_CERT", str(cert))
    monkeypatch.setenv("VACM_TLS_KEY", str(key))
    monkeypatch.setenv("VACM_ENV_TOKEN", TOKEN)
    address = secured_worker(ServerSecurity.from_env())
    # A plain-text client cannot talk to it.
    monkeypatch.delenv("VACM_ENV_TOKEN")
    with pytest.raises(RemoteEnvError) as plain:
        RemoteVectorEnv(address, timeout=5)
    assert plain.value.code == grpc.StatusCode.UNAVAILABLE
    # TLS and the token: it works, and the name check passes through the override.
    monkeypatch.setenv("VACM_ENV_TOKEN", TOKEN)
    monkeypatch.setenv("VACM_ENV_TLS_CA", str(cert))
    monkeypatch.setenv("VACM_ENV_TLS_DOMAIN", "vacm-worker")
    env = RemoteVectorEnv(address, timeout=10)
    try:
        observations, _ = env.reset(seed=1)
        assert observations["image"].shape == (2, 32, 32, 3)
    finally:
        env.close()


def test_half_a_tls_setting_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("VACM_TLS_CERT", str(tmp_path / "cert.pem"))
    monkeypatch.delenv("VACM_TLS_KEY", raising=False)
    with pytest.raises(ValueError, match="VACM_TLS_CERT and VACM_TLS_KEY"):
        ServerSecurity.from_env()
    monkeypatch.setenv("VACM_TLS_KEY", str(tmp_path / "missing.key"))
    with pytest.raises(ValueError, match="cannot read it"):
        ServerSecurity.from_env()
