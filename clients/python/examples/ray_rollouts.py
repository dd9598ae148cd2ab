"""N closed-loop rollouts of the `fish_control` fish on a Ray cluster: a pool of sph-cosim servers (one
Ray actor each, server i on node i mod n) and one Ray task per rollout, each a PI controller that
holds its own target surge speed through the undulation frequency.

    pip install "./clients/python[ray,gym]"
    python clients/python/examples/ray_rollouts.py --rollouts 4 --servers 2 --periods 3 --resolution 12

Without --address it starts a local Ray instance kept on 127.0.0.1 (`sph_cosim.cluster.use_loopback`);
with --address it joins a running cluster, where `sph-cosim` must be on every node's PATH (or
--binary). Prints each rollout's server, target, final frequency and speed, and the wall time.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Dict, List


def closed_loop(address: str, target: float, periods: float, overrides: List[str]) -> Dict[str, float]:
    """A PI speed controller on one fish (defined in __main__: Ray ships it by value)."""
    import gymnasium as gym

    import sph_cosim  # noqa: F401  registers the environment

    env = gym.make("sph_cosim/FishSwim-v0", address=address, overrides=overrides, target_speed=target, max_episode_steps=10**9)
    fish = env.unwrapped
    action = fish.initial_action.copy()
    f0, lo, hi, dt = float(action[1]), float(fish.action_space.low[1]), float(fish.action_space.high[1]), fish.control_dt
    env.reset(seed=0)
    smooth, integral, speed = 0.0, 0.0, 0.0
    for _ in range(int(math.ceil(periods / f0 / dt))):
        obs, _, terminated, _, _ = env.step(action)
        if terminated:
            break
        speed = float(obs[0])
        smooth += min(1.0, dt * float(action[1])) * (speed - smooth)
        error = target - smooth
        wanted = f0 + 8.0 * error + 4.0 * (integral + error * dt)
        action[1] = min(hi, max(lo, wanted))
        if action[1] == wanted:
            integral += error * dt
    env.close()
    return {"frequency": float(action[1]), "speed": smooth}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--address", default=None, help="a running Ray cluster (default: a local one on 127.0.0.1)")
    p.add_argument("--servers", type=int, default=2)
    p.add_argument("--rollouts", type=int, default=4)
    p.add_argument("--periods", type=float, default=3.0)
    p.add_argument("--resolution", type=int, default=12)
    p.add_argument("--binary", default=None, help="sph-cosim on the nodes (default: from PATH)")
    opts = p.parse_args()

    from sph_cosim.cluster import ServerPool, use_loopback

    if opts.address is None:
        use_loopback()  # before Ray is imported
    import ray

    if opts.address is None:
        ray.init(address="local", log_to_driver=False, include_dashboard=False)  # a new local instance
    else:
        ray.init(address=opts.address)
    pool = ServerPool(opts.servers, binary=opts.binary)
    try:
        task = ray.remote(num_cpus=1)(closed_loop)
        targets = [0.04 + 0.02 * k for k in range(opts.rollouts)]
        overrides = [f"resolution.particles={opts.resolution}"]
        started = time.perf_counter()
        results = ray.get(
            [task.remote(pool.addresses[k % opts.servers], t, opts.periods, overrides) for k, t in enumerate(targets)]
        )
        wall = time.perf_counter() - started
        for k, (t, r) in enumerate(zip(targets, results)):
            print(
                f"rollout {k}: server {k % opts.servers} (node {pool.nodes[k % opts.servers][:8]}), target {t:.3f} L/T, "
                f"frequency {r['frequency']:.3f}/T, speed {r['speed']:.4f} L/T"
            )
        print(f"{opts.rollouts} rollouts of {opts.periods} periods on {opts.servers} servers in {wall:.1f} s")
    finally:
        pool.close()
        ray.shutdown()


if __name__ == "__main__":
    main()
