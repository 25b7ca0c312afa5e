"""Shared test helpers: the `tandem` binary the Rust build made (the
reference the package is checked against) and running it."""

import json
import os
import subprocess
import tempfile
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def tandem_bin() -> str:
    path = os.environ.get("TANDEM_BIN")
    if not path or not Path(path).is_file():
        pytest.fail("TANDEM_BIN must name the tandem binary: run the tests with ./dev test")
    return path


def run_cli(tandem_bin: str, *args: str) -> list[dict]:
    """Runs `tandem ARGS…` and parses one JSON object per stdout line."""
    out = subprocess.run([tandem_bin, *args], capture_output=True, text=True, timeout=120, check=True)
    return [json.loads(line) for line in out.stdout.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def platform(tandem_bin):
    """`tandem up` on free ports with its data in a fresh directory; its
    gRPC address from the line it prints first."""
    data = tempfile.TemporaryDirectory()
    proc = subprocess.Popen(
        [tandem_bin, "up", "--grpc=127.0.0.1:0", "--http=127.0.0.1:0", "--data", data.name],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    words = line.split()
    assert "on" in words, f"no address in {line!r}"
    addr = words[words.index("on") + 1]
    # Keep draining stdout so the platform never blocks on a full pipe.
    threading.Thread(target=proc.stdout.read, daemon=True).start()
    yield addr
    proc.terminate()
    proc.wait(timeout=30)
    data.cleanup()
