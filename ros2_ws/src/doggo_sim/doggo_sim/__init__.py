"""Doggo on the 3-DoF bench in PyBullet: world, Gymnasium env, evaluation and training."""

from gymnasium.envs.registration import register, registry

ENV_ID = "DoggoBalance-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="doggo_sim.learning.env:DoggoBalanceEnv")
