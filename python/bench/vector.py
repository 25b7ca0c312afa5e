"""How fast Python steps the grid world: the package's vector environment
(N worlds per native call), its single environment through the Gymnasium
API, and a pure-Python grid world (checked to play exactly as the native
one first). `--json` prints one JSON object.

    python python/bench/vector.py [--envs 256] [--seconds 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

import tandem
from pure_python_grid import PyGrid


def vector_rate(n: int, seconds: float) -> float:
    env = tandem.GridVectorEnv(n)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 4, size=(1024, n), dtype=np.int64)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for row in actions:
            env.step(row)
        steps += len(actions) * n
    return steps / (time.perf_counter() - start)


def single_rate(seconds: float) -> float:
    env = tandem.GridEnv(optimum=False)
    env.reset(seed=0)
    actions = np.random.default_rng(1).integers(0, 4, size=4096).tolist()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        steps += len(actions)
    return steps / (time.perf_counter() - start)


def check_pure_python(episodes: int = 20) -> int:
    """Plays the pure-Python world beside the native one; returns the steps
    compared (raises if any differs)."""
    env = tandem.GridEnv(observation="dict", optimum=False)
    feat = tandem.GridEnv(optimum=False)
    rng = np.random.default_rng(2)
    compared = 0
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        feat.reset(seed=seed)
        py = PyGrid(obs["trees"].tolist())
        done = False
        while not done:
            a = int(rng.integers(0, 4))
            obs, r, te, tr, info = env.step(a)
            f, *_ = feat.step(a)
            pf, pr, pte, ptr, pevent = py.step(a)
            if (pr, pte, ptr, pevent) != (r, te, tr, info["event"]) or not np.allclose(pf, f):
                raise AssertionError(f"the pure-Python world differs at seed {seed}, step {py.steps}")
            compared += 1
            done = te or tr
    return compared


def pure_python_rate(seconds: float) -> float:
    layout = tandem.GridEnv(observation="dict", optimum=False).reset(seed=0)[0]["trees"].tolist()
    actions = np.random.default_rng(1).integers(0, 4, size=4096).tolist()
    world, steps, start = PyGrid(layout), 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            _, _, terminated, truncated, _ = world.step(a)
            if terminated or truncated:
                world = PyGrid(layout)
        steps += len(actions)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    compared = check_pure_python()
    result = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "vector_envs": args.envs,
        "vector_steps_per_s": vector_rate(args.envs, args.seconds),
        "single_env_steps_per_s": single_rate(args.seconds),
        "pure_python_steps_per_s": pure_python_rate(args.seconds),
        "pure_python_steps_checked": compared,
    }
    result["vector_over_pure_python"] = result["vector_steps_per_s"] / result["pure_python_steps_per_s"]
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>28}: {v:,.0f}" if isinstance(v, float) else f"{k:>28}: {v}")


if __name__ == "__main__":
    main()
