"""Saved policies as NumPy and PyTorch networks, from a checkpoint's
``manifest.json`` and ``model.safetensors`` (DESIGN §5)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from tandem import _native


@dataclass(frozen=True)
class Layer:
    """One dense layer of the manifest's architecture."""

    name: str
    weight: np.ndarray  # (outputs, inputs), as PyTorch's nn.Linear
    bias: np.ndarray
    activation: str  # "tanh" or "identity"


def _forward(layers: list[Layer], x: np.ndarray) -> np.ndarray:
    for layer in layers:
        x = x @ layer.weight.T + layer.bias
        if layer.activation == "tanh":
            x = np.tanh(x)
    return x


@dataclass(frozen=True)
class Policy:
    """An actor-critic policy: ``logits``/``act`` from the actor, ``value``
    from the critic, the manifest (what the inputs are, how it was trained)
    and the tensors by name."""

    manifest: dict[str, Any]
    tensors: dict[str, np.ndarray]
    actor: list[Layer]
    critic: list[Layer]

    @property
    def input_len(self) -> int:
        """How many features the policy reads."""
        return self.actor[0].weight.shape[1]

    def _batch(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if x.shape[-1] != self.input_len:
            raise ValueError(f"inputs of {x.shape[-1]} features, the policy reads {self.input_len}")
        return x

    def logits(self, obs) -> np.ndarray:
        """Action logits (left, right, front, back) for one input or a batch."""
        return _forward(self.actor, self._batch(obs))

    def log_probs(self, obs) -> np.ndarray:
        """Log-probabilities of the four actions."""
        z = self.logits(obs)
        z = z - z.max(axis=-1, keepdims=True)
        return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))

    def act(self, obs) -> np.ndarray | int:
        """The greedy action(s), as the agent service chooses."""
        a = self.logits(obs).argmax(axis=-1)
        return int(a) if np.ndim(a) == 0 else a

    def value(self, obs) -> np.ndarray:
        """The critic's value estimate(s)."""
        return _forward(self.critic, self._batch(obs))[..., 0]

    def to_torch(self):
        """The actor and critic as ``torch.nn.Sequential`` modules (a
        ``torch.nn.ModuleDict`` with keys ``actor`` and ``critic``), weights
        copied. Needs PyTorch (``pip install tandem[torch]``)."""
        import torch
        from torch import nn

        def sequential(layers: list[Layer]) -> nn.Sequential:
            modules: list[nn.Module] = []
            for layer in layers:
                linear = nn.Linear(layer.weight.shape[1], layer.weight.shape[0])
                with torch.no_grad():
                    linear.weight.copy_(torch.from_numpy(layer.weight))
                    linear.bias.copy_(torch.from_numpy(layer.bias))
                modules.append(linear)
                if layer.activation == "tanh":
                    modules.append(nn.Tanh())
            return nn.Sequential(*modules)

        return nn.ModuleDict({"actor": sequential(self.actor), "critic": sequential(self.critic)})


def load_policy(source: str) -> Policy:
    """Loads a policy: a checkpoint directory (``manifest.json`` +
    ``model.safetensors``, as the trainer and the registry write them) or a
    shipped one by name (``"pretrain"``: Stage I; ``"shared"``: π_sh).

    Raises ``OSError`` for unreadable files and ``ValueError`` for a model
    that is not a policy or whose tensors disagree with its manifest."""
    manifest_text, tensors = _native.read_checkpoint(str(source))
    manifest = json.loads(manifest_text)
    if manifest.get("kind") != "policy":
        raise ValueError(f"{source}: a {manifest.get('kind')} model is not a policy")
    layers: dict[str, list[Layer]] = {"actor": [], "critic": []}
    for entry in manifest["architecture"]:
        head = entry["name"].split(".")[0]
        weight, bias = tensors[f"{entry['name']}.weight"], tensors[f"{entry['name']}.bias"]
        if weight.shape != (entry["outputs"], entry["inputs"]) or bias.shape != (entry["outputs"],):
            raise ValueError(f"{source}: tensor {entry['name']} disagrees with the manifest")
        layers[head].append(Layer(entry["name"], weight, bias, entry["activation"]))
    return Policy(manifest, dict(tensors), layers["actor"], layers["critic"])
