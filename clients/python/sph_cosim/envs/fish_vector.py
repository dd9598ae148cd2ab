"""``FishSwimVectorEnv``: ``num_envs`` fish on one server, stepped together by ``StepMany``.

Made by ``gym.make_vec("sph_cosim/FishSwim-v0", num_envs=N, vectorization_mode="vector_entry_point",
address=...)`` (the default mode for this id), with the keyword arguments of
:class:`~sph_cosim.envs.fish.FishSwimEnv`; ``addresses=[...]`` instead of ``address`` places fish
``i`` on server ``i mod len(addresses)`` (servers of a :class:`~sph_cosim.cluster.ServerPool` on any
Ray node), with one ``StepMany`` per server per step, the calls in flight together. Each sub-environment is a ``FishSwimEnv`` with its own
session; one ``step`` sends all the communication steps in one ``StepMany`` call, which the server
runs concurrently, so the transitions are bit for bit those of ``N`` single environments given the
same actions.

Autoreset follows Gymnasium 1.x's default, next-step mode (``metadata["autoreset_mode"]``): the
step after a sub-environment's episode ended ignores its action and resets it, returning the reset
observation with reward 0 and ``terminated``/``truncated`` false. The reset is server-side (the
state saved after ``init`` is restored: no scene rebuild). ``reset(seed=s)`` seeds sub-environment
``i`` with ``s + i``; the dynamics are deterministic, so seeds matter only to what a caller draws
from ``np_random``.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..client import Client, _step_groups
from .fish import FishSwimEnv


class FishSwimVectorEnv(VectorEnv):
    """``num_envs`` swimming fish on the server at ``address``, stepped by one ``StepMany`` call."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        address: Optional[str] = None,
        token: Optional[str] = None,
        timeout: Optional[float] = 600.0,
        render_mode: Optional[str] = None,
        addresses: Optional[Sequence[str]] = None,
        **kwargs: Any,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, not {num_envs!r}")
        servers = list(addresses) if addresses else ([address] if address else [])
        if not servers:
            raise ValueError("give the server's address (or addresses=[...] for fish on several servers)")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        # Fish i lives on servers[i % len(servers)]; each server gets one StepMany per step.
        self._clients = {a: Client(a, token=token, timeout=timeout) for a in dict.fromkeys(servers)}
        self.envs: List[FishSwimEnv] = []
        try:
            for i in range(self.num_envs):
                a = servers[i % len(servers)]
                self.envs.append(FishSwimEnv(a, client=self._clients[a], render_mode=render_mode, **kwargs))
        except Exception:
            self.close()
            raise
        first = self.envs[0]
        self.single_action_space = first.action_space
        self.single_observation_space = first.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.control_dt = first.control_dt
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)

    def reset(
        self, *, seed: Optional[Union[int, Sequence[Optional[int]]]] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None or isinstance(seed, int):
            seeds: Sequence[Optional[int]] = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        observations, infos = [], {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            obs, info = env.reset(seed=s, options=options)
            observations.append(obs)
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        return np.stack(observations), infos

    def step(self, actions: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have {self.num_envs} rows, got shape {actions.shape}")
        # Check every action before anything is sent: a bad one changes no session.
        inputs = [None if self._autoreset[i] else env._inputs(actions[i]) for i, env in enumerate(self.envs)]
        stepping = [i for i, x in enumerate(inputs) if x is not None]
        entries = [(self.envs[i]._session, self.control_dt, inputs[i]) for i in stepping]
        groups: Dict[Client, List[int]] = {}
        for k, i in enumerate(stepping):
            groups.setdefault(self.envs[i]._client, []).append(k)
        results = _step_groups(entries, groups) if stepping else []
        by_env = dict(zip(stepping, results))
        obs = np.zeros((self.num_envs, *self.single_observation_space.shape), dtype=self.single_observation_space.dtype)
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        terminated = np.zeros(self.num_envs, dtype=np.bool_)
        truncated = np.zeros(self.num_envs, dtype=np.bool_)
        infos: Dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            if i in by_env:
                obs[i], rewards[i], terminated[i], truncated[i], info = env._transition(by_env[i])
            else:
                obs[i], info = env.reset()
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def render(self) -> Optional[Tuple[np.ndarray, ...]]:
        """Each sub-environment's vorticity frame (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(env.render() for env in self.envs)  # type: ignore[misc]

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
        for c in self._clients.values():
            c.close()
