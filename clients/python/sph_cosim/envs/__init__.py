"""Gymnasium environments on an sph-cosim server.

``sph_cosim/FishSwim-v0``: a NACA0012 fish (the server's ``fish_control`` scene by default) driven by
its four undulation inputs at every communication step.

>>> import gymnasium as gym                                            # doctest: +SKIP
>>> env = gym.make("sph_cosim/FishSwim-v0", address="127.0.0.1:50051") # doctest: +SKIP
>>> obs, info = env.reset(seed=0)                                      # doctest: +SKIP
>>> envs = gym.make_vec("sph_cosim/FishSwim-v0", num_envs=4,           # doctest: +SKIP
...                     vectorization_mode="vector_entry_point", address="127.0.0.1:50051")
"""

from .fish import FishSwimEnv
from .fish_vector import FishSwimVectorEnv

__all__ = ["FishSwimEnv", "FishSwimVectorEnv", "register_envs"]


def register_envs() -> None:
    """Registers ``sph_cosim/FishSwim-v0`` with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "sph_cosim/FishSwim-v0" not in registry:
        register(
            id="sph_cosim/FishSwim-v0",
            entry_point="sph_cosim.envs.fish:FishSwimEnv",
            vector_entry_point="sph_cosim.envs.fish_vector:FishSwimVectorEnv",
        )


register_envs()
