"""Open-loop frequency sweep of the `fish_control` fish: for each undulation frequency, the mean
surge speed and the mean power over the last simulated period, from rest each time (one session;
every run restores the state saved right after Init, so nothing is rebuilt).

    sph-cosim serve &                      # LISTENING 127.0.0.1:50051
    python clients/python/examples/fish_frequency_sweep.py --address 127.0.0.1:50051 --periods 8

Writes a PNG of speed and power against frequency (`--png`).
"""

from __future__ import annotations

import argparse
import time

from sph_cosim import Client, StepDiscarded


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--address", default="127.0.0.1:50051")
    p.add_argument("--frequencies", default="0.5,0.75,1.0,1.25,1.5")
    p.add_argument("--periods", type=float, default=8.0, help="periods simulated per frequency")
    p.add_argument("--resolution", type=int, default=None)
    p.add_argument("--png", default="fish_frequency_sweep.png")
    opts = p.parse_args()
    freqs = [float(x) for x in opts.frequencies.split(",")]
    overrides = [f"resolution.particles={opts.resolution}"] if opts.resolution else []
    rows = []
    with Client(opts.address, timeout=3600) as client:
        with client.init(scene="fish_control", overrides=overrides) as s:
            start = s.save()
            for f in freqs:
                s.restore(start)
                started = time.perf_counter()
                duration = opts.periods / f
                h = 0.1 / f
                n = max(1, int(round(duration / h)))
                status = "ok"
                try:
                    for _ in range(n):
                        r = s.step(h, inputs={"fish.frequency": f})
                except StepDiscarded as e:
                    status = f"discarded at t = {e.time:.3f}"
                out = s.get(["fish.mean_speed", "fish.mean_power", "fish.froude_efficiency"])
                rows.append((f, out["fish.mean_speed"], out["fish.mean_power"], out["fish.froude_efficiency"], status))
                print(
                    f"f = {f:5.3f}: speed {out['fish.mean_speed']:+.4f}  power {out['fish.mean_power']:.4e}  "
                    f"efficiency {out['fish.froude_efficiency']:+.3f}  ({status}, {time.perf_counter() - started:.1f} s)"
                )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    ax[0].plot([r[0] for r in rows], [r[1] for r in rows], "o-")
    ax[0].set_xlabel("frequency")
    ax[0].set_ylabel("mean surge speed (last period)")
    ax[1].plot([r[0] for r in rows], [r[2] for r in rows], "s-")
    ax[1].set_xlabel("frequency")
    ax[1].set_ylabel("mean power (last period)")
    fig.tight_layout()
    fig.savefig(opts.png, dpi=120)
    print(f"wrote {opts.png}")


if __name__ == "__main__":
    main()
