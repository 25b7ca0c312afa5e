"""Tandem from Python.

- ``gymnasium.make("tandem/Grid-v0", ...)``: the grid world of DESIGN §2.
- ``gymnasium.make("tandem/Assist-v0", ...)``: the shared-autonomy MDP of
  DESIGN §3 with a simulated human and ``z1`` from a cVAE.
- ``gymnasium.make_vec("tandem/Grid-v0", num_envs=N)`` (or
  :class:`tandem.GridVectorEnv`): N worlds stepped in one native call.
- :func:`tandem.plan`: the exact planner.
- :func:`tandem.load_policy`: a saved or shipped policy as NumPy/PyTorch.
- :class:`tandem.Client`: trials, recorded steps, jobs and models of a
  running platform over gRPC.

Every rule runs in the Rust crates (``tandem._native``); nothing here
re-implements one.
"""

import gymnasium

from tandem._native import Z1_LEN, cell_kinds
from tandem.client import Client, TandemError
from tandem.envs import AssistEnv, GridEnv
from tandem.models import Policy, load_policy
from tandem.planner import Plan, plan
from tandem.vector import GridVectorEnv

#: Names of the cell kinds, indexed by the codes in ``state["cells"]``.
CELL_KINDS = tuple(cell_kinds())

__all__ = [
    "CELL_KINDS",
    "Z1_LEN",
    "AssistEnv",
    "Client",
    "GridEnv",
    "GridVectorEnv",
    "Plan",
    "Policy",
    "TandemError",
    "load_policy",
    "plan",
]


def _register() -> None:
    registry = gymnasium.envs.registration.registry
    if "tandem/Grid-v0" not in registry:
        gymnasium.register(
            id="tandem/Grid-v0",
            entry_point="tandem.envs:GridEnv",
            vector_entry_point="tandem.vector:GridVectorEnv",
        )
    if "tandem/Assist-v0" not in registry:
        gymnasium.register(id="tandem/Assist-v0", entry_point="tandem.envs:AssistEnv")


_register()
