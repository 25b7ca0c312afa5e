"""Saved and shipped models as NumPy and PyTorch networks, checked against
the fused engine the agent service runs."""

import numpy as np
import pytest
import torch

import tandem
from conftest import REPO
from tandem import _native


@pytest.mark.parametrize("source", ["pretrain", "shared", str(REPO / "services/models/assets/shared")])
def test_numpy_and_torch_networks_equal_the_fused_engine(source):
    policy = tandem.load_policy(source)
    native = _native.NativePolicy(source)
    x = np.random.default_rng(3).uniform(-1, 1, size=(64, policy.input_len)).astype(np.float32)
    want = np.asarray(native.log_probs(x), dtype=np.float32).reshape(64, 4)
    np.testing.assert_allclose(policy.log_probs(x), want, atol=1e-5)
    assert (policy.act(x) == want.argmax(axis=1)).all()
    nets = policy.to_torch()
    with torch.no_grad():
        logits = nets["actor"](torch.from_numpy(x)).numpy()
        value = nets["critic"](torch.from_numpy(x)).numpy()[:, 0]
    np.testing.assert_allclose(torch.log_softmax(torch.from_numpy(logits), -1).numpy(), want, atol=1e-5)
    np.testing.assert_allclose(value, policy.value(x), atol=1e-4)


def test_the_shipped_stage_one_policy_solves_a_layout():
    env = tandem.GridEnv()
    policy = tandem.load_policy("pretrain")
    obs, info = env.reset(seed=3)
    total, done = 0.0, False
    while not done:
        obs, r, terminated, truncated, step = env.step(policy.act(obs))
        total += r
        done = terminated or truncated
    assert step["event"] == "goal" and total >= 0.9 * info["optimum"]


def test_what_is_not_a_policy_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not a policy"):
        tandem.load_policy("cvae")
    with pytest.raises(ValueError, match="neither a model directory"):
        tandem.load_policy(str(tmp_path / "missing"))
    (tmp_path / "manifest.json").write_text("{}")
    with pytest.raises(OSError):
        tandem.load_policy(str(tmp_path))
    with pytest.raises(ValueError, match="reads 40"):
        tandem.load_policy("pretrain").act(np.zeros(3))
