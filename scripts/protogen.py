"""Generates the Python stubs of ``proto/`` into ``envserver/vacm/`` (checked in).

    .venv/bin/python scripts/protogen.py [--check]

A developer tool (it needs grpcio-tools), not part of the env-server package.

Decision: the stubs are checked in rather than generated at install time, so that the
package (and its Docker image) runs with only ``grpcio`` and ``protobuf``, without
``grpcio-tools``, and so that a change to the contract shows in review as a change to the
generated code. ``--check`` (and a test) regenerates into a temporary folder and fails if the
checked-in files differ: they cannot go stale unnoticed.
"""

from __future__ import annotations

import argparse
import filecmp
import sys
import tempfile
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
PACKAGE_ROOT = REPOSITORY / "envserver"  # the distribution the stubs are part of
PROTO_ROOT = REPOSITORY / "proto"
PROTO_FILES = ("vacm/env/v1/env_service.proto",)
GENERATED = (
    "vacm/env/v1/env_service_pb2.py",
    "vacm/env/v1/env_service_pb2.pyi",
    "vacm/env/v1/env_service_pb2_grpc.py",
)
PACKAGE_INITS = ("vacm/__init__.py", "vacm/env/__init__.py", "vacm/env/v1/__init__.py")


def generate(out: Path) -> list[Path]:
    """Runs grpcio-tools' protoc on ``PROTO_FILES`` into ``out``; returns the files made."""
    from grpc_tools import protoc

    out.mkdir(parents=True, exist_ok=True)
    arguments = [
        "grpc_tools.protoc",
        f"-I{PROTO_ROOT}",
        f"--python_out={out}",
        f"--pyi_out={out}",
        f"--grpc_python_out={out}",
        *(str(PROTO_ROOT / p) for p in PROTO_FILES),
    ]
    if protoc.main(arguments) != 0:
        raise RuntimeError(f"protoc failed on {PROTO_FILES}")
    for init in PACKAGE_INITS:
        (out / init).parent.mkdir(parents=True, exist_ok=True)
        (out / init).write_text('"""Generated from proto/ by scripts/protogen.py."""\n')
    return [out / f for f in (*GENERATED, *PACKAGE_INITS)]


def stale_files() -> list[str]:
    """Checked-in generated files that differ from a fresh generation."""
    with tempfile.TemporaryDirectory() as scratch:
        generate(Path(scratch))
        return [
            f
            for f in (*GENERATED, *PACKAGE_INITS)
            if not (PACKAGE_ROOT / f).is_file()
            or not filecmp.cmp(Path(scratch) / f, PACKAGE_ROOT / f, shallow=False)
        ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="fail if the stubs are stale")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_files()
        if stale:
            sys.exit(f"stale generated stubs: {stale}; run scripts/protogen.py")
        print("generated stubs are up to date")
        return
    for path in generate(PACKAGE_ROOT):
        print(f"wrote {path.relative_to(REPOSITORY)}")


if __name__ == "__main__":
    main()
