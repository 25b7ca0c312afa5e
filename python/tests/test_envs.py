"""tandem/Grid-v0 and tandem/Assist-v0 as Gymnasium defines environments,
and as the Rust CLI plays the same layouts."""

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tandem
from conftest import run_cli


@pytest.mark.parametrize("observation", ["features", "dict"])
def test_grid_passes_the_gymnasium_checker(observation):
    check_env(gym.make("tandem/Grid-v0", observation=observation).unwrapped, skip_render_check=False)


@pytest.mark.parametrize("kwargs", [{}, {"human": "expert", "override_p": 0.8}, {"z1": "zeroed"}, {"cvae": None}])
def test_assist_passes_the_gymnasium_checker(kwargs):
    check_env(gym.make("tandem/Assist-v0", **kwargs).unwrapped)


def test_a_seed_draws_the_layout_the_cli_samples_with_the_cli_planners_optimum(tandem_bin, tmp_path):
    env = gym.make("tandem/Grid-v0", observation="dict")
    for seed in (0, 3, 17, 123456789):
        obs, info = env.reset(seed=seed)
        sampled = run_cli(tandem_bin, "env", "sample", "--seed", str(seed))[0]
        assert obs["trees"].tolist() == sampled["trees"]
        layout = tmp_path / f"{seed}.json"
        layout.write_text(json.dumps(sampled))
        planned = run_cli(tandem_bin, "env", "plan", "--layout", str(layout))[0]
        assert info["optimum"] == planned["return"]
        assert tandem.plan(sampled) == tandem.Plan(planned["return"], tuple(planned["actions"]))


def test_episodes_equal_the_cli_trace_step_for_step(tandem_bin, tmp_path):
    """Random actions on sampled layouts (of two grids) through Python, then
    the same layout and actions through `tandem env trace`: every step's
    reward, event, position, payload, trees, s3 and flags agree."""
    rng = np.random.default_rng(5)
    grids = [{}, {"n_c": 6, "n_r": 4, "p_max": 2, "wrap": False, "max_steps": 60}]
    compared = 0
    for grid in grids:
        env = gym.make("tandem/Grid-v0", observation="dict", **grid)
        config = tmp_path / "config.json"
        config.write_text(json.dumps(env.unwrapped.config))
        for seed in range(6):
            obs, _ = env.reset(seed=seed)
            layout = tmp_path / f"layout-{seed}.json"
            layout.write_text(json.dumps({"trees": obs["trees"].tolist()}))
            ours, actions = [], []
            done = False
            while not done:
                # Random actions hit walls, trees and the storage alike.
                a = int(rng.integers(0, 4))
                obs, reward, terminated, truncated, info = env.step(a)
                actions.append(a)
                ours.append((reward, info["event"], obs, terminated, truncated))
                done = terminated or truncated
            trace = run_cli(
                tandem_bin, "env", "trace", "--layout", str(layout), "--config", str(config),
                "--actions", ",".join(map(str, actions)),
            )
            assert len(trace) == len(ours)
            for line, (reward, event, obs, terminated, truncated) in zip(trace, ours):
                assert line["reward"] == reward
                assert line["event"] == event
                assert line["pos"] == obs["position"].tolist()
                assert line["payload"] == obs["payload"]
                assert line["trees"] == obs["trees"].tolist()
                assert line["s3"] == obs["s3"].reshape(-1).tolist()
                assert (line["terminated"], line["truncated"]) == (terminated, truncated)
                compared += 1
    assert compared > 300


def test_features_are_the_policy_input_of_the_dict_state():
    """The features observation and the dict observation describe one state:
    the one-hots name the position and payload, the tail is s3 scaled."""
    feat = gym.make("tandem/Grid-v0")
    both = gym.make("tandem/Grid-v0", observation="dict")
    f, _ = feat.reset(seed=9)
    d, _ = both.reset(seed=9)
    for a in [0, 0, 2, 1, 3, 0, 0, 0]:
        f, *_ = feat.step(a)
        d, *_ = both.step(a)
        sector, ring = d["position"]
        assert f[sector] == 1 and f[:8].sum() == 1
        assert f[8 + ring] == 1 and f[8:11].sum() == 1
        assert f[11 + d["payload"]] == 1 and f[11:16].sum() == 1
        s3 = d["s3"].reshape(-1)
        np.testing.assert_allclose(f[16:], np.where(s3 < 0, -1.0, s3 / 8.0))


def test_info_carries_the_exact_optimum_of_the_layout():
    env = gym.make("tandem/Grid-v0")
    _, info = env.reset(seed=3)
    layout = env.unwrapped.state()["trees"].tolist()
    assert info["optimum"] == tandem.plan(layout).return_ == 526
    # Playing the plan earns exactly the optimum.
    total = 0.0
    for a in tandem.plan(layout).actions:
        _, r, terminated, _, info = env.step(a)
        total += r
    assert terminated and info["event"] == "goal" and total == 526


def test_an_explicit_layout_is_played_and_bad_input_is_refused():
    env = gym.make("tandem/Grid-v0", observation="dict")
    trees = [[0, 0, 0], [2, 0, 0]] + [[0, 0, 0]] * 6
    obs, info = env.reset(options={"layout": trees})
    assert obs["trees"].tolist() == trees and info["optimum"] == 470
    with pytest.raises(ValueError, match="action"):
        env.step(7)
    with pytest.raises(ValueError, match="storage"):
        env.reset(options={"layout": [[1, 0, 0]] + [[0, 0, 0]] * 7})
    with pytest.raises(ValueError, match="n_c"):
        gym.make("tandem/Grid-v0", n_c=1)
    with pytest.raises(ValueError, match="observation"):
        gym.make("tandem/Grid-v0", observation="pixels")


def test_rgb_array_draws_the_cells_as_the_web_page_colours_them():
    env = gym.make("tandem/Grid-v0", render_mode="rgb_array", render_size=468)
    env.reset(options={"layout": [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 3, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]})
    img = env.render()
    assert img.shape == (468, 468, 3) and img.dtype == np.uint8

    def at(sector, ring, frac=0.5, turn=0.3):
        # A point inside the cell, off its centre's tree dots.
        g_r0, ring_w, step = 468 * 0.13, (468 * 0.44 - 468 * 0.13) / 3, 2 * np.pi / 8
        a = -np.pi / 2 - (sector + turn) * step
        rad = g_r0 + (ring + frac) * ring_w
        return tuple(img[int(234 + rad * np.sin(a)), int(234 + rad * np.cos(a))])

    assert at(0, 1) == (0xFA, 0xF8, 0xF3)  # empty
    assert at(0, 0, turn=0.35) == (0xD4, 0xE3, 0xF2)  # storage
    assert at(4, 0) == (0xCF, 0xE8, 0xC8)  # the tree cell the arm reaches
    assert at(4, 1, frac=0.3) in {(0xE3, 0xE1, 0xDA), (0xA9, 0xA7, 0xA0)}  # shadowed (with its hatch)
    # The head (at the storage) is drawn over the storage cell's centre.
    assert tuple(img[int(234 - (468 * 0.13 + 0.5 * (468 * 0.44 - 468 * 0.13) / 3)), 234]) == (0xF0, 0xB4, 0x29)


def test_ansi_marks_the_end_effector_and_each_cell_kind():
    env = gym.make("tandem/Grid-v0", render_mode="ansi", p_max=1)
    env.reset(options={"layout": [[0, 0, 0], [1, 2, 0]] + [[0, 0, 0]] * 6})
    env.step(0)  # cut the one tree at (1, 0): the head is full
    text = env.render()
    lines = text.splitlines()
    assert lines[0] == "step 1  payload 1"
    # The head is at (1, 0), now empty; the trees behind it are reachable
    # but the full head cannot take them.
    assert lines[2].startswith("  1 |[  .]  2! ")
    assert lines[1] == "  0 |   S    .    . "


def test_assist_z1_follows_the_human_and_the_ablations_zero_it():
    on = gym.make("tandem/Assist-v0", human="random")
    zeroed = gym.make("tandem/Assist-v0", human="random", z1="zeroed")
    without = gym.make("tandem/Assist-v0", human="random", cvae=None)
    seen = []
    for env in (on, zeroed, without):
        obs, info = env.reset(seed=4)
        z = [obs[40:45].copy()]
        for _ in range(10):
            obs, r, terminated, truncated, info = env.step(0)
            z.append(obs[40:45].copy())
            np.testing.assert_array_equal(obs[40:45], info["z1"])
            # The one-hot of the human's proposal closes the observation.
            assert obs[45:].sum() == 1
            if terminated or truncated:
                break
        seen.append(np.array(z))
    assert np.abs(seen[0]).max() > 0.1 and len({tuple(np.round(r, 4)) for r in seen[0]}) > 1
    assert not seen[1].any() and not seen[2].any()


def _z1_trace(env, seed, steps=8):
    obs, _ = env.reset(seed=seed)
    z = [obs[40:45].copy()]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(0)
        if terminated or truncated:
            break
        z.append(obs[40:45].copy())
    return np.array(z)


def test_assist_oracle_z1_names_the_preset_and_shuffled_z1_is_the_last_episodes():
    for k, human in enumerate(["expert", "least-noisy", "medium", "random"]):
        z = _z1_trace(gym.make("tandem/Assist-v0", human=human, z1="oracle"), seed=3)
        np.testing.assert_array_equal(z, np.tile(np.eye(5)[k], (len(z), 1)))
    on = gym.make("tandem/Assist-v0", human="random")
    shuffled = gym.make("tandem/Assist-v0", human="random", z1="shuffled")
    first = _z1_trace(on, seed=4)
    # No episode before the first: nothing to show.
    assert not _z1_trace(shuffled, seed=4).any()
    # The next episode (another layout) shows the previous one's z1, step by step.
    second = _z1_trace(shuffled, seed=11)
    n = min(len(first), len(second))
    np.testing.assert_allclose(second[:n], first[:n], rtol=1e-6)
    assert np.abs(_z1_trace(on, seed=11)[:n] - first[:n]).max() > 1e-3


def test_assist_rewards_are_c1_r1_plus_c2_r2_and_override_executes_the_human():
    env = gym.make("tandem/Assist-v0", human="expert", c1=2.0, c2=3.0, override_p=1.0)
    env.reset(seed=2)
    overrides = 0
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(1)
        assert reward == pytest.approx(2.0 * info["r1"] + 3.0 * info["r2"])
        if info["human"] is not None:
            assert info["executed"] == info["human"]
            overrides += info["overridden"]
        else:
            assert info["executed"] == 1
        if terminated or truncated:
            break
    assert overrides > 0
    with pytest.raises(ValueError, match="preset"):
        gym.make("tandem/Assist-v0", human="nobody")
    with pytest.raises(ValueError, match="n_c=8"):
        gym.make("tandem/Assist-v0", n_c=6)
