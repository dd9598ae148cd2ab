"""The vector environment of `sph_cosim/FishSwim-v0` (StepMany underneath) against a real server:
spaces, bit-identical transitions to single environments, next-step autoreset, seeding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sph_cosim  # noqa: F401  registers the environment
from sph_cosim.envs import FishSwimEnv, FishSwimVectorEnv

COARSE = ["resolution.particles=12"]
N = 4


@pytest.fixture()
def venv(server):
    e = gym.make_vec(
        "sph_cosim/FishSwim-v0",
        num_envs=N,
        vectorization_mode="vector_entry_point",
        address=server.address,
        overrides=COARSE,
        max_episode_steps=3,
    )
    yield e
    e.close()


def test_make_vec_gives_the_step_many_environment_with_batched_spaces(venv, server):
    assert isinstance(venv.unwrapped, FishSwimVectorEnv)
    assert venv.num_envs == N
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = FishSwimEnv(server.address, overrides=COARSE)
    try:
        assert venv.single_action_space == single.action_space
        assert venv.single_observation_space == single.observation_space
    finally:
        single.close()
    assert venv.action_space.shape == (N, 4)
    assert venv.observation_space.shape == (N, 9)
    obs, info = venv.reset(seed=3)
    assert obs.shape == (N, 9) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    assert np.all(info["time"] == 0.0) and np.all(info["_time"])
    assert [e.np_random_seed for e in venv.unwrapped.envs] == [3, 4, 5, 6]


def test_transitions_equal_four_single_environments_bit_for_bit_through_an_autoreset(venv, server):
    singles = [FishSwimEnv(server.address, overrides=COARSE, max_episode_steps=3) for _ in range(N)]
    try:
        venv.action_space.seed(11)
        obs, _ = venv.reset(seed=0)
        single_obs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(singles)])
        assert obs.tobytes() == single_obs.tobytes()
        done = np.zeros(N, dtype=bool)
        saw_autoreset = False
        for _ in range(5):
            actions = venv.action_space.sample()
            obs, rewards, terminated, truncated, infos = venv.step(actions)
            for i, e in enumerate(singles):
                if done[i]:
                    # Next-step autoreset: the action is ignored, the env is reset.
                    expected = (e.reset()[0], 0.0, False, False)
                    saw_autoreset = True
                else:
                    o, r, te, tr, _ = e.step(actions[i])
                    expected = (o, r, te, tr)
                got = (obs[i], rewards[i], terminated[i], truncated[i])
                assert got[0].tobytes() == expected[0].tobytes(), i
                assert got[1:] == expected[1:], i
            done = terminated | truncated
        assert saw_autoreset, "the episodes of 3 steps ended and were reset within 5 steps"
    finally:
        for e in singles:
            e.close()


def test_a_bad_action_steps_no_environment(venv):
    venv.reset(seed=0)
    times = [e._session.time for e in venv.unwrapped.envs]
    actions = np.tile(venv.unwrapped.envs[0].initial_action, (N, 1))
    actions[2, 1] = 99.0  # far above the frequency bound
    with pytest.raises(ValueError):
        venv.step(actions)
    assert [e._session.time for e in venv.unwrapped.envs] == times
    with pytest.raises(ValueError):
        venv.step(actions[:2])
