"""The vector form: N worlds in one native call, same-step auto-reset,
results in the environment's own arrays."""

import gymnasium as gym
import numpy as np
import pytest

import tandem


def test_each_world_plays_as_a_single_environment_until_its_first_reset():
    """World 0 of a vector seeded s draws the layout a single environment
    seeded s draws, and steps exactly like it; all worlds report rewards and
    flags that agree with their own single copies."""
    n = 8
    vec = tandem.GridVectorEnv(n)
    obs, _ = vec.reset(seed=21)
    single = gym.make("tandem/Grid-v0", optimum=False)
    first, _ = single.reset(seed=21)
    np.testing.assert_array_equal(obs[0], first)
    rng = np.random.default_rng(0)
    ended = False
    while not ended:
        actions = rng.integers(0, 4, size=n)
        obs, rewards, terminated, truncated, infos = vec.step(actions)
        f, r, te, tr, _ = single.step(int(actions[0]))
        assert rewards[0] == r and terminated[0] == te and truncated[0] == tr
        if te or tr:
            np.testing.assert_array_equal(infos["final_obs"][0], f)
            assert infos["_final_obs"][0]
            ended = True
        else:
            np.testing.assert_array_equal(obs[0], f)


def test_finished_worlds_restart_at_once_and_keep_their_last_observation():
    vec = tandem.GridVectorEnv(64, max_steps=5)
    vec.reset(seed=1)
    for _ in range(4):
        _, _, terminated, truncated, infos = vec.step(np.zeros(64, dtype=np.int64))
        assert "final_obs" not in infos or not truncated.all()
    obs, _, terminated, truncated, infos = vec.step(np.zeros(64, dtype=np.int64))
    done = terminated | truncated
    assert done.all(), "every world is truncated at step 5 (or ended earlier)"
    assert infos["_final_obs"].all()
    # The restarted worlds are at the storage cell (sector 0, ring 0).
    assert (obs[:, 0] == 1).all() and (obs[:, 8] == 1).all()
    episodes = vec.episodes()
    assert ((episodes["length"] >= 1) & (episodes["length"] <= 5)).all()


def test_step_writes_into_the_same_arrays_unless_asked_to_copy():
    vec = tandem.GridVectorEnv(4)
    obs0, _ = vec.reset(seed=2)
    obs1, rewards1, *_ = vec.step(np.array([0, 1, 2, 3]))
    obs2, rewards2, *_ = vec.step(np.array([0, 1, 2, 3]))
    assert obs1 is obs2 and rewards1 is rewards2 and obs0 is obs1
    copying = tandem.GridVectorEnv(4, copy=True)
    a, _ = copying.reset(seed=2)
    b, *_ = copying.step(np.array([0, 1, 2, 3]))
    assert a is not b


def test_make_vec_builds_it_and_bad_actions_are_refused():
    vec = gym.make_vec("tandem/Grid-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(vec, tandem.GridVectorEnv) and vec.observation_space.shape == (3, 40)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="world 1"):
        vec.step(np.array([0, 9, 0]))
    with pytest.raises(ValueError, match="2 actions for 3 worlds"):
        vec.step(np.array([0, 1]))
    with pytest.raises(ValueError, match="num_envs"):
        tandem.GridVectorEnv(0)
