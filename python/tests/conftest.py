"""Shared test helpers: the `tandem` binary the Rust build made (the
reference the package is checked against) and running it."""

import json
import os
import subprocess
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
