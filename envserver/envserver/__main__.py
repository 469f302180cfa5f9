"""``python -m envserver serve|preview|bench``.

    python -m envserver serve --env vacm/ValveScrew-v0 --num-envs K --port P
        [--bind ADDR] [--scenario S] [--env-option KEY=VALUE ...]

``serve`` binds 127.0.0.1 unless ``--bind`` says otherwise, prints ``listening on
ADDR:PORT`` (the port it bound, also for ``--port 0``) as its one line on stdout, logs to
stderr, and on SIGTERM or SIGINT stops accepting, finishes the request in hand, closes the
envs and exits 0.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

import envserver
from envserver.registration import VALVE_SCREW_ID


def parse_env_option(text: str) -> tuple[str, object]:
    """``KEY=VALUE``; VALUE is read as JSON when it parses (numbers, lists, objects)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"env option {text!r} is not KEY=VALUE")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def health_check(address: str, timeout: float) -> int:
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    from envserver.security import ClientSecurity

    security = ClientSecurity.from_env()
    with security.channel(address) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        try:
            status = stub.Check(
                health_pb2.HealthCheckRequest(), timeout=timeout, metadata=security.metadata()
            ).status
        except grpc.RpcError as error:
            print(f"{address}: {error.code().name}: {error.details()}", file=sys.stderr)
            return 1
    name = health_pb2.HealthCheckResponse.ServingStatus.Name(status)
    print(f"{address}: {name}")
    return 0 if status == health_pb2.HealthCheckResponse.SERVING else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m envserver", description=__doc__.split("\n\n")[0]
    )
    commands = parser.add_subparsers(dest="command", required=True)
    serve = commands.add_parser("serve", help="run an env worker (gRPC)")
    serve.add_argument("--env", default=VALVE_SCREW_ID, help="registered gymnasium id")
    serve.add_argument("--num-envs", type=int, default=1, help="K, envs hosted by this worker")
    serve.add_argument("--port", type=int, required=True, help="TCP port; 0 picks a free one")
    serve.add_argument("--bind", default="127.0.0.1", help="address to bind (default loopback)")
    serve.add_argument("--scenario", help="the envs' starting scenario (valve and mock envs)")
    serve.add_argument(
        "--env-option",
        "-o",
        type=parse_env_option,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a gymnasium.make keyword argument (repeatable), e.g. -o action_mode=robel",
    )
    serve.add_argument("--log-level", default="INFO")
    check = commands.add_parser("health", help="exit 0 if a worker reports SERVING")
    check.add_argument("address", help="HOST:PORT of the worker")
    check.add_argument("--timeout", type=float, default=5.0)
    commands.add_parser("preview", help="see python -m envserver.preview --help", add_help=False)
    commands.add_parser("bench", help="see python -m envserver.bench --help", add_help=False)
    args, rest = parser.parse_known_args(argv)
    if args.command == "preview":
        from envserver import preview

        preview.main(rest)
        return 0
    if args.command == "bench":
        from envserver import bench

        bench.main(rest)
        return 0
    if args.command == "health":
        return health_check(args.address, args.timeout)
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    logging.basicConfig(
        level=args.log_level.upper(),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    kwargs = dict(args.env_option)
    if args.scenario:
        kwargs["scenario"] = args.scenario
    if args.num_envs < 1:
        parser.error("--num-envs must be >= 1")
    from envserver import service

    logging.getLogger("envserver").info("envserver %s", envserver.__version__)
    return service.serve(args.env, args.num_envs, args.bind, args.port, kwargs)


if __name__ == "__main__":
    sys.exit(main())
