"""What the grid environments share: the configuration as the Rust crates
take it, the observation spaces, and the text picture of ``render_mode="ansi"``."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium import spaces

from tandem import _native


def grid_json(n_c: int = 8, n_r: int = 3, p_max: int = 4, wrap: bool = True, max_steps: int = 100) -> str:
    """The grid configuration of DESIGN §2 as JSON (the paper's defaults).

    The Rust side validates it and raises ``ValueError`` naming the field."""
    return json.dumps(
        {"n_c": int(n_c), "n_r": int(n_r), "p_max": int(p_max), "wrap": bool(wrap), "max_steps": int(max_steps)}
    )


def feature_space(config: str) -> spaces.Box:
    """The 40-float features (on the default grid) of DESIGN §2: one-hots in
    {0, 1} and ``s3`` scaled into [-1, 1)."""
    return spaces.Box(-1.0, 1.0, shape=(_native.feature_len(config),), dtype=np.float32)


def dict_space(config: dict[str, Any]) -> spaces.Dict:
    """``s_RP`` and the trees as a dict: the end effector's cell, its payload,
    the trees per cell, ``s3`` per cell and each cell's kind code."""
    n_c, n_r, p_max = config["n_c"], config["n_r"], config["p_max"]
    return spaces.Dict(
        {
            "position": spaces.MultiDiscrete([n_c, n_r]),
            "payload": spaces.Discrete(p_max + 1),
            "trees": spaces.Box(0, 255, shape=(n_c, n_r), dtype=np.uint8),
            "s3": spaces.Box(-1, n_c - 1, shape=(n_c, n_r), dtype=np.int16),
            "cells": spaces.Box(0, len(_native.cell_kinds()) - 1, shape=(n_c, n_r), dtype=np.uint8),
        }
    )


def dict_observation(state: dict[str, Any]) -> dict[str, Any]:
    """A native state as an element of :func:`dict_space`."""
    return {
        "position": np.asarray(state["position"], dtype=np.int64),
        "payload": int(state["payload"]),
        "trees": state["trees"],
        "s3": state["s3"],
        "cells": state["cells"],
    }


_GLYPH = {"empty": " .", "storage": " S", "subgoal": "+", "shadowed": "~", "full": "!"}


def ansi(state: dict[str, Any]) -> str:
    """A text picture: one line per sector, one column per ring (ring 0
    nearest the base). ``S`` is the storage, a count with ``+`` trees that
    can be cut now, ``~`` trees the arm cannot reach, ``!`` trees the full
    head cannot take; brackets mark the end effector's cell."""
    kinds = _native.cell_kinds()
    sector, ring = state["position"]
    trees, cells = state["trees"], state["cells"]
    lines = [f"step {state['steps']}  payload {state['payload']}"]
    for s in range(trees.shape[0]):
        row = []
        for r in range(trees.shape[1]):
            kind = kinds[cells[s, r]]
            glyph = _GLYPH[kind] if kind in ("empty", "storage") else f"{trees[s, r]}{_GLYPH[kind]}"
            row.append(f"[{glyph:>3}]" if (s, r) == (sector, ring) else f" {glyph:>3} ")
        lines.append(f"{s:>3} |" + "".join(row))
    return "\n".join(lines) + "\n"
