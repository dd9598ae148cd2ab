"""Closed-loop swimming: a PI controller holds a target surge speed of the `fish_control` fish by
changing its undulation frequency at every communication step (the Gymnasium environment
`sph_cosim/FishSwim-v0` carries the co-simulation calls).

    sph-cosim serve &                      # LISTENING 127.0.0.1:50051
    python clients/python/examples/fish_pi_speed.py --address 127.0.0.1:50051 --target 0.08 --periods 30

The measured speed is the surge speed low-pass filtered over one undulation period (it oscillates at
twice the tail-beat frequency); the frequency stays within the server's bounds, with anti-windup.
Writes a PNG of speed and target against time (`--png`).
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import sph_cosim  # noqa: F401  registers sph_cosim/FishSwim-v0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--address", default="127.0.0.1:50051")
    p.add_argument("--target", type=float, default=0.08, help="target surge speed (L per T; the free fish_control fish reaches 0.07 at f = 1 after 14 periods, 0.13 at f = 1.4)")
    p.add_argument("--periods", type=float, default=30.0, help="simulated undulation periods (30 settle the loop within 3 %% of 0.08 at 20 per L)")
    p.add_argument("--resolution", type=int, default=None, help="particles per body length (scene default)")
    p.add_argument("--kp", type=float, default=8.0, help="proportional gain (Hz per unit speed error)")
    p.add_argument("--ki", type=float, default=4.0, help="integral gain (Hz per unit speed error and second)")
    p.add_argument("--png", default="fish_pi_speed.png")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override (repeatable)")
    opts = p.parse_args()

    overrides = ([f"resolution.particles={opts.resolution}"] if opts.resolution else []) + opts.set
    env = gym.make("sph_cosim/FishSwim-v0", address=opts.address, overrides=overrides, target_speed=opts.target, max_episode_steps=10**9)
    fish = env.unwrapped
    action = fish.initial_action.copy()
    f0 = float(action[1])
    f_lo, f_hi = float(fish.action_space.low[1]), float(fish.action_space.high[1])
    dt = fish.control_dt
    steps = int(math.ceil(opts.periods / f0 / dt))
    obs, _ = env.reset(seed=0)
    smooth, integral = 0.0, 0.0
    times, speeds, freqs = [], [], []
    started = time.perf_counter()
    for k in range(steps):
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated:
            print(f"step {k}: the server discarded the step ({info.get('discarded')}); stopping")
            break
        # One-period low-pass of the surge speed.
        a = min(1.0, dt * float(action[1]))
        smooth += a * (float(obs[0]) - smooth)
        error = opts.target - smooth
        wanted = f0 + opts.kp * error + opts.ki * (integral + error * dt)
        f = min(f_hi, max(f_lo, wanted))
        if f == wanted:
            integral += error * dt
        action[1] = f
        times.append(info["time"])
        speeds.append(smooth)
        freqs.append(f)
        if k % max(1, steps // 10) == 0 or k == steps - 1:
            print(f"t = {info['time']:7.3f}  speed = {smooth:+.4f}  target = {opts.target:.4f}  frequency = {f:.3f}")
    wall = time.perf_counter() - started
    env.close()
    last = speeds[-max(1, len(speeds) // 10):] if speeds else [float("nan")]
    final = float(np.mean(last))
    print(f"final speed {final:.4f} (target {opts.target:.4f}, error {abs(final - opts.target) / opts.target:.1%}); {wall:.1f} s wall")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    ax[0].plot(times, speeds, label="surge speed (one-period low-pass)")
    ax[0].axhline(opts.target, color="k", ls="--", label="target")
    ax[0].set_ylabel("speed")
    ax[0].legend()
    ax[1].plot(times, freqs)
    ax[1].set_ylabel("frequency (Hz)")
    ax[1].set_xlabel("time")
    fig.tight_layout()
    fig.savefig(opts.png, dpi=120)
    print(f"wrote {opts.png}")


if __name__ == "__main__":
    main()
