"""Closed-loop control over the co-simulation interface: hold the kinetic energy of a decaying
Taylor–Green vortex at a set point with a PI controller acting on the uniform body force `force_x`.

The force feeds (or brakes) a mean flow along x whose energy makes up for the vortex's viscous decay;
the loop gain has the sign of that mean flow, so the controller keeps it positive (it never brakes
harder than the momentum it has put in), and anti-windup stops the integral at a bound.

    sph-cosim serve &                      # LISTENING 127.0.0.1:50051
    python clients/python/examples/energy_control.py --address 127.0.0.1:50051 --steps 40

Each communication step reads the `kinetic_energy` output and sets the input for the next step; a
DISCARD (a guard tripped) is reported and the controller backs off.
"""

from __future__ import annotations

import argparse
import time

from sph_cosim import Client, StepDiscarded


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--address", default="127.0.0.1:50051")
    p.add_argument("--token", default=None)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--resolution", type=int, default=24)
    p.add_argument("--target", type=float, default=0.9, help="set point as a fraction of the initial energy")
    opts = p.parse_args()

    with Client(opts.address, token=opts.token) as client:
        with client.init(scene="taylor_green", overrides=[f"resolution.particles={opts.resolution}"]) as s:
            lo, hi = s.variable("force_x").min, s.variable("force_x").max
            e0 = s.get(["kinetic_energy"])["kinetic_energy"]
            target = opts.target * e0
            kp, ki = 2.0 / e0, 4.0 / e0
            integral, force, momentum = 0.0, 0.0, 0.0
            h = 2 * s.suggested_step
            started = time.perf_counter()
            print(f"{s.fluid_particles} particles, step {h:.3g} s, target E = {target:.4e}")
            for k in range(opts.steps):
                try:
                    r = s.step(h, inputs={"force_x": force})
                except StepDiscarded as e:
                    print(f"step {k}: discarded ({e.diagnostics.guard}); halving the force")
                    force *= 0.5
                    continue
                error = target - r.outputs["kinetic_energy"]
                wanted = kp * error + ki * (integral + error * h)
                # Braking may remove at most the mean momentum pushed in so far (per unit mass).
                brake_limit = -momentum / h
                force = min(hi, max(lo, brake_limit, wanted))
                if force == wanted:
                    integral += error * h
                momentum += force * h
                if k % 5 == 0 or k == opts.steps - 1:
                    print(
                        f"t = {r.time:6.3f}  E/E0 = {r.outputs['kinetic_energy'] / e0:.4f}  "
                        f"force_x = {force:+.3f}  Ma = {r.diagnostics.max_speed_over_c0:.3f}  substeps = {r.substeps}"
                    )
            final = s.get(["kinetic_energy"])["kinetic_energy"] / e0
            print(f"final E/E0 = {final:.4f} (target {opts.target}); {time.perf_counter() - started:.2f} s wall")


if __name__ == "__main__":
    main()
