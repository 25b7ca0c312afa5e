"""The committed gRPC stubs (tandem/v1) are what proto/ generates now."""

from pathlib import Path

import grpc_tools
from grpc_tools import protoc

from conftest import REPO


def test_generated_stubs_match_the_protos(tmp_path):
    protos = sorted(str(p.relative_to(REPO / "proto")) for p in (REPO / "proto/tandem/v1").glob("*.proto"))
    code = protoc.main(
        ["protoc", f"-I{REPO / 'proto'}", f"-I{Path(grpc_tools.__file__).parent / '_proto'}", f"--python_out={tmp_path}", f"--grpc_python_out={tmp_path}", f"--pyi_out={tmp_path}", *protos]
    )
    assert code == 0
    fresh = sorted(p.name for p in (tmp_path / "tandem/v1").iterdir())
    committed = REPO / "python/tandem/v1"
    assert fresh == sorted(p.name for p in committed.iterdir() if p.suffix in (".py", ".pyi") and p.name != "__init__.py")
    for name in fresh:
        assert (tmp_path / "tandem/v1" / name).read_text() == (committed / name).read_text(), (
            f"python/tandem/v1/{name} is stale: regenerate it (see python/README.md)"
        )
