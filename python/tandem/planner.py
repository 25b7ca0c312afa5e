"""The exact planner (DESIGN §2) from Python."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from tandem import _native
from tandem._grid import grid_json

ACTION_NAMES = ("left", "right", "front", "back")


@dataclass(frozen=True)
class Plan:
    """An optimal action sequence (0 left, 1 right, 2 front, 3 back) and its
    grid return."""

    return_: int
    actions: tuple[int, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """The actions by name."""
        return tuple(ACTION_NAMES[a] for a in self.actions)


def plan(layout: Sequence[Sequence[int]] | dict, **config) -> Plan:
    """The optimal plan of a layout: ``trees[sector][ring]`` (or the JSON form
    ``{"trees": [...]}``) on a grid of ``n_c``, ``n_r``, ``p_max``, ``wrap``,
    ``max_steps`` (the paper's defaults). The planner optimises over an
    unbounded horizon, as ``tandem env plan`` does.

    Raises ``ValueError`` for a layout or configuration the rules refuse."""
    trees = layout["trees"] if isinstance(layout, dict) else layout
    return_, actions = _native.plan(grid_json(**config), [[int(t) for t in sector] for sector in trees])
    return Plan(return_, tuple(actions))
