"""Stable-Baselines3 trains on tandem/Grid-v0 as on any Gymnasium environment."""

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env

import tandem  # noqa: F401  (registers the environments)


def test_sb3_ppo_trains_a_few_thousand_steps():
    env = gym.make("tandem/Grid-v0", optimum=False)
    check_env(env)
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=64, n_epochs=2, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=3072)
    assert model.num_timesteps >= 3072
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(np.asarray(action)))
