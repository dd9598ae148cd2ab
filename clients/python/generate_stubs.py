"""Regenerate the gRPC stubs in sph_cosim/v1/ from ../../proto (needs grpcio-tools).

    python clients/python/generate_stubs.py            # write the stubs
    python clients/python/generate_stubs.py --check    # fail if the committed stubs are stale

The proto root maps onto the package root, so `sph_cosim/v1/cosim.proto` becomes the module
`sph_cosim.v1.cosim_pb2` and the generated imports resolve inside this package.
"""

from __future__ import annotations

import argparse
import filecmp
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PROTO_ROOT = HERE.parent.parent / "proto"
PROTO = "sph_cosim/v1/cosim.proto"
GENERATED = ["cosim_pb2.py", "cosim_pb2.pyi", "cosim_pb2_grpc.py"]


def generate(out: Path) -> None:
    from grpc_tools import protoc  # type: ignore[import-untyped]

    args = [
        "grpc_tools.protoc",
        f"-I{PROTO_ROOT}",
        f"--python_out={out}",
        f"--pyi_out={out}",
        f"--grpc_python_out={out}",
        str(PROTO_ROOT / PROTO),
    ]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare with the committed stubs")
    opts = parser.parse_args()
    if not opts.check:
        generate(HERE)
        print(f"wrote {', '.join(GENERATED)} under {HERE / 'sph_cosim' / 'v1'}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        stale = [
            name
            for name in GENERATED
            if not filecmp.cmp(Path(tmp) / "sph_cosim" / "v1" / name, HERE / "sph_cosim" / "v1" / name, shallow=False)
        ]
    if stale:
        print(f"stale generated stubs: {', '.join(stale)}; run python clients/python/generate_stubs.py", file=sys.stderr)
        return 1
    print("generated stubs are up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
