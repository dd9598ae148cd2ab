"""The `fish_control` fish as an FMI 3.0 FMU, driven by FMPy with a frequency schedule: no server,
no client library, only the FMU and a standard FMI master.

    sph-cosim fmu fish_control --out fish_control.fmu
    python clients/python/examples/fmu_fish_schedule.py --fmu fish_control.fmu --png fmu_fish.png

The schedule holds the undulation frequency at 1/T, ramps it to 1.4/T and holds it there (FMPy
interpolates the input table linearly at each communication point). Prints the mean surge speed
over the last period of each phase and the wall time; writes a PNG of the frequency, the distance
swum and the surge speed against time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import fmpy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmu", default="fish_control.fmu", help="made by `sph-cosim fmu fish_control`")
    p.add_argument("--stop", type=float, default=12.0, help="simulated time, in periods T")
    p.add_argument("--ramp", default="5,7", help="the frequency ramp's start and end, in T")
    p.add_argument("--high", type=float, default=1.4, help="the frequency after the ramp, 1/T")
    p.add_argument("--interval", type=float, default=0.1, help="communication step, T")
    p.add_argument("--png", default="fmu_fish.png")
    opts = p.parse_args()
    t0, t1 = (float(x) for x in opts.ramp.split(","))
    schedule = np.array(
        [(0.0, 1.0), (t0, 1.0), (t1, opts.high), (opts.stop, opts.high)],
        dtype=[("time", float), ("fish.frequency", float)],
    )
    started = time.perf_counter()
    r = fmpy.simulate_fmu(
        opts.fmu,
        stop_time=opts.stop,
        output_interval=opts.interval,
        input=schedule,
        output=["fish.x", "fish.vx", "fish.mean_speed", "fish.frequency"],
    )
    wall = time.perf_counter() - started
    t = r["time"]
    print(f"fmu: {opts.fmu}, {len(t) - 1} communication steps of {opts.interval} T to t = {t[-1]:.3g} T in {wall:.1f} s")
    for label, end in [("at 1.0/T", t0), (f"at {opts.high}/T", opts.stop)]:
        k = int(np.argmin(np.abs(t - end)))
        print(f"  mean surge speed over the period before t = {t[k]:.3g} T ({label}): {r['fish.mean_speed'][k]:.4f} L/T")
    print(f"  distance swum: {r['fish.x'][-1] - r['fish.x'][0]:.3f} L")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    ax[0].plot(t, r["fish.frequency"], color="tab:purple")
    ax[0].set_ylabel("frequency f T")
    ax[1].plot(t, r["fish.x"] - r["fish.x"][0], color="tab:blue")
    ax[1].set_ylabel("distance swum / L")
    ax[2].plot(t, r["fish.vx"], color="tab:gray", lw=0.8, label="surge speed (instantaneous)")
    ax[2].plot(t, r["fish.mean_speed"], color="tab:red", label="mean over the last period")
    ax[2].set_ylabel("speed / (L/T)")
    ax[2].set_xlabel("t / T")
    ax[2].legend(loc="upper left", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle("fish_control as an FMI 3.0 FMU under FMPy: a frequency schedule")
    fig.tight_layout()
    fig.savefig(opts.png, dpi=110)
    print(f"  wrote {opts.png}")


if __name__ == "__main__":
    main()
