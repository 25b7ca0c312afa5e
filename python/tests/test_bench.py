"""The speed benchmark's baseline is the same game: the pure-Python grid
world plays step for step as the native one (what `bench/vector.py`
checks before timing), and the benchmark reports its figures."""

import json
import subprocess
import sys

from conftest import REPO


def test_the_benchmark_runs_and_its_pure_python_baseline_plays_the_same_game():
    out = subprocess.run(
        [sys.executable, str(REPO / "python/bench/vector.py"), "--envs", "16", "--seconds", "0.2", "--json"],
        capture_output=True, text=True, timeout=120, check=True,
    )
    result = json.loads(out.stdout)
    assert result["pure_python_steps_checked"] > 500
    for key in ("vector_steps_per_s", "single_env_steps_per_s", "pure_python_steps_per_s"):
        assert result[key] > 0
