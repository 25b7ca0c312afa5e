"""``tandem/Grid-v0`` and ``tandem/Assist-v0``: Gymnasium environments whose
every step runs in the Rust crates."""

from __future__ import annotations

import json
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from tandem import _native
from tandem._grid import ansi, dict_observation, dict_space, feature_space, grid_json

_SEED_BOUND = 2**63


def _native_seed(env: gymnasium.Env, seed: int | None) -> int:
    """The seed of the native layout stream: the caller's, else one drawn
    from the environment's ``np_random`` (so one seed fixes every episode)."""
    if seed is not None:
        return int(seed)
    return int(env.np_random.integers(0, _SEED_BOUND))


class _RadialGridEnv(gymnasium.Env):
    """What both environments share: the grid configuration, the native
    world behind them (``self._world``: ``state()`` and ``render(size)``),
    rendering, and explicit layouts in ``reset``."""

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}
    _world: Any

    def _configure(self, grid: dict[str, Any], render_mode: str | None, render_size: int) -> None:
        self.config_json = grid_json(**grid)
        self.config = json.loads(self.config_json)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: take one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.render_size = render_size

    @staticmethod
    def _layout(options: dict[str, Any] | None) -> list[list[int]] | None:
        layout = (options or {}).get("layout")
        return None if layout is None else [list(map(int, s)) for s in layout]

    def state(self) -> dict[str, Any]:
        """The world now: position, payload, steps, trees, ``s3`` and cell kinds."""
        return self._world.state()

    def render(self):
        if self.render_mode == "rgb_array":
            return self._world.render(self.render_size)
        if self.render_mode == "ansi":
            return ansi(self._world.state())
        return None


class GridEnv(_RadialGridEnv):
    """The ``adaptive_grid`` world of DESIGN §2.

    Observations are the network features (``observation="features"``, 40
    floats on the default grid) or a dict (``observation="dict"``: position,
    payload, trees, ``s3``, cell kinds). Actions are 0 left, 1 right, 2 front,
    3 back. An episode terminates at the goal or when trapped and is
    truncated after ``max_steps``. ``info`` holds the step's ``event`` and the
    layout's exact ``optimum`` (the planner's grid return; ``None`` with
    ``optimum=False``). ``reset(options={"layout": trees})`` plays an
    explicit layout (``trees[sector][ring]``)."""

    def __init__(
        self, n_c: int = 8, n_r: int = 3, p_max: int = 4, wrap: bool = True, max_steps: int = 100,
        observation: str = "features",
        optimum: bool = True,
        render_mode: str | None = None,
        render_size: int = 468,
    ) -> None:
        self._configure(dict(n_c=n_c, n_r=n_r, p_max=p_max, wrap=wrap, max_steps=max_steps), render_mode, render_size)
        if observation not in ("features", "dict"):
            raise ValueError(f'observation {observation!r}: take "features" or "dict"')
        self.observation_mode = observation
        self._with_optimum = optimum
        self._world = _native.Grid(self.config_json, 0)
        self.observation_space = feature_space(self.config_json) if observation == "features" else dict_space(self.config)
        self.action_space = spaces.Discrete(4)
        self._optimum: int | None = None

    def _observe(self) -> Any:
        if self.observation_mode == "dict":
            return dict_observation(self._world.state())
        out = np.empty(self.observation_space.shape, dtype=np.float32)
        self._world.features(out)
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._world.reset(_native_seed(self, seed), self._layout(options))
        self._optimum = self._world.optimum()[0] if self._with_optimum else None
        return self._observe(), {"optimum": self._optimum}

    def step(self, action):
        reward, event, terminated, truncated = self._world.step(int(action))
        info = {"event": event, "optimum": self._optimum}
        return self._observe(), float(reward), terminated, truncated, info


class AssistEnv(_RadialGridEnv):
    """The shared-autonomy MDP of DESIGN §3: the caller is the agent.

    Each step a simulated human (``human``: expert, least-noisy, medium or
    random) proposes an action; with ``override_p`` the proposal may replace
    the agent's; the reward is ``c1·R1 + c2·R2`` (``r1_scale`` literal or
    normalised). The observation is the shared policy's input: grid features
    ++ ``z1`` ++ onehot(a_H + 1), with ``z1`` encoded by ``cvae`` (a model
    directory, the shipped ``"cvae"``, or ``None`` for zero) against the
    Stage I ``surrogate`` (``"pretrain"`` shipped). ``z1="zeroed"`` is the
    paper's ablation; ``"shuffled"`` shows the previous episode's ``z1``,
    ``"oracle"`` a one-hot of the preset (what any ``z1`` could know at best). ``info`` holds the event, ``r1``, ``r2``, the human's
    and the agent's actions, the executed one and whether it was an override."""

    def __init__(
        self, n_c: int = 8, n_r: int = 3, p_max: int = 4, wrap: bool = True, max_steps: int = 100,
        human: str = "medium",
        c1: float = 10.0,
        c2: float = 10.0,
        override_p: float | None = None,
        r1_scale: str = "literal",
        cvae: str | None = "cvae",
        surrogate: str = "pretrain",
        z1: str = "on",
        render_mode: str | None = None,
        render_size: int = 468,
    ) -> None:
        self._configure(dict(n_c=n_c, n_r=n_r, p_max=p_max, wrap=wrap, max_steps=max_steps), render_mode, render_size)
        assist = json.dumps({"c1": c1, "c2": c2, "override_p": override_p, "r1_scale": r1_scale})
        self._world = _native.Assist(self.config_json, assist, human, 0, cvae, surrogate, z1)
        # Grid features in [-1, 1], then z1 (the encoder's mean, unbounded),
        # then the one-hot of the human's proposal.
        n = self._world.observation_len()
        grid = n - _native.Z1_LEN - 5
        low = np.concatenate([-np.ones(grid), np.full(_native.Z1_LEN, -np.inf), np.zeros(5)]).astype(np.float32)
        high = np.concatenate([np.ones(grid), np.full(_native.Z1_LEN, np.inf), np.ones(5)]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(4)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs = np.empty(self.observation_space.shape, dtype=np.float32)
        self._world.reset(obs, _native_seed(self, seed), self._layout(options))
        return obs, {"human": self._world.proposal(), "z1": np.asarray(self._world.z1(), dtype=np.float32)}

    def step(self, action):
        obs = np.empty(self.observation_space.shape, dtype=np.float32)
        reward, info = self._world.step(int(action), obs)
        terminated, truncated = info.pop("terminated"), info.pop("truncated")
        info["z1"] = np.asarray(self._world.z1(), dtype=np.float32)
        return obs, float(reward), terminated, truncated, info
