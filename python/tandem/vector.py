"""``tandem/Grid-v0`` as a :class:`gymnasium.vector.VectorEnv`: N worlds
stepped in one native call that writes straight into this object's NumPy
arrays."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from tandem import _native
from tandem._grid import feature_space, grid_json


class GridVectorEnv(VectorEnv):
    """N grid worlds with same-step auto-reset.

    A finished episode restarts at once on a fresh layout: the observation
    returned for it is the new episode's first, and ``infos["final_obs"]``
    (rows where ``infos["_final_obs"]``) holds the last observation of the
    one that ended, as Gymnasium's ``AutoresetMode.SAME_STEP`` defines.
    World ``i`` draws its layouts from stream ``i`` of the seed.

    With ``copy=False`` (the default) ``step`` returns the same arrays every
    time, rewritten in place: nothing is copied, which is what lets Python
    step millions of worlds a second. Copy what you keep (``copy=True`` does
    it for you)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        n_c: int = 8,
        n_r: int = 3,
        p_max: int = 4,
        wrap: bool = True,
        max_steps: int = 100,
        copy: bool = False,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.config_json = grid_json(n_c, n_r, p_max, wrap, max_steps)
        self.config = json.loads(self.config_json)
        self.num_envs = num_envs
        self.copy = copy
        self.single_observation_space = feature_space(self.config_json)
        self.single_action_space = spaces.Discrete(4)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        n, f = num_envs, self.single_observation_space.shape[0]
        self._obs = np.zeros((n, f), dtype=np.float32)
        self._final = np.zeros((n, f), dtype=np.float32)
        self._rewards = np.zeros(n, dtype=np.float32)
        self._terminated = np.zeros(n, dtype=bool)
        self._truncated = np.zeros(n, dtype=bool)
        self._native = _native.VecGrid(self.config_json, n, 0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Starts every world on a fresh layout (``seed`` fixes them all)."""
        super().reset(seed=seed)
        native_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63))
        self._native = _native.VecGrid(self.config_json, self.num_envs, native_seed)
        self._native.observe(self._obs)
        return (self._obs.copy() if self.copy else self._obs), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.int64)
        self._native.step(actions, self._obs, self._final, self._rewards, self._terminated, self._truncated)
        done = self._terminated | self._truncated
        infos: dict[str, Any] = {}
        if done.any():
            infos = {"final_obs": self._final.copy(), "_final_obs": done}
        if self.copy:
            return self._obs.copy(), self._rewards.copy(), self._terminated.copy(), self._truncated.copy(), infos
        return self._obs, self._rewards, self._terminated, self._truncated, infos

    def episodes(self) -> dict[str, np.ndarray]:
        """Return, length and success of the episode that ended most recently
        in each world."""
        returns, lengths, successes = self._native.episodes()
        return {
            "return": np.asarray(returns, dtype=np.float32),
            "length": np.asarray(lengths, dtype=np.int64),
            "success": np.asarray(successes, dtype=bool),
        }
