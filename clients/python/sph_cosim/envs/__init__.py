"""Gymnasium environments on an sph-cosim server.

``sph_cosim/FishSwim-v0``: a NACA0012 fish (the server's ``fish_control`` scene by default) driven by
its four undulation inputs at every communication step.

>>> import gymnasium as gym                                            # doctest: +SKIP
>>> env = gym.make("sph_cosim/FishSwim-v0", address="127.0.0.1:50051") # doctest: +SKIP
>>> obs, info = env.reset(seed=0)                                      # doctest: +SKIP
"""

from .fish import FishSwimEnv

__all__ = ["FishSwimEnv", "register_envs"]


def register_envs() -> None:
    """Registers ``sph_cosim/FishSwim-v0`` with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if "sph_cosim/FishSwim-v0" not in registry:
        register(id="sph_cosim/FishSwim-v0", entry_point="sph_cosim.envs.fish:FishSwimEnv")


register_envs()
