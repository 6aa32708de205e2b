"""Throughput of probeopt.solar.sun_position vs pvlib's numpy SPA on the same inputs.

Draws N random (instant, site) cases (years 1800-2200, any latitude/longitude, varied pressure,
temperature and elevation, ΔT given explicitly), times the jit-compiled ``sun_position`` after a
warm-up call (compile time reported separately) and ``pvlib.solarposition.spa_python(how='numpy')``
(the method ``get_solarposition`` calls 'nrel_numpy'), then prints positions/s, the speed ratio
and the largest zenith/azimuth differences. ``--quick`` uses N = 10^4.

The ratio is of wall times in one process. XLA may run ours on several threads, pvlib runs on
one, so the CPU times (all threads) are printed as well, with the load average: on a busy
machine the wall ratio falls towards the CPU-time ratio.

    python experiments/benchmarks/bench_solar.py [--quick] [--n N] [--repeat R]
"""

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pvlib  # noqa: E402

from probeopt import solar  # noqa: E402


def _cases(n: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    lo = np.datetime64("1800-01-01", "s").astype(np.int64)
    hi = np.datetime64("2200-01-01", "s").astype(np.int64)
    unix = rng.uniform(lo, hi, n)
    return dict(
        unix=unix,
        lat=rng.uniform(-90, 90, n),
        lon=rng.uniform(-180, 180, n),
        elev=rng.uniform(0, 4000, n),
        pres=rng.uniform(600, 1050, n),
        temp=rng.uniform(-30, 40, n),
        delta_t=rng.uniform(-5, 150, n),
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="N = 10^4")
    p.add_argument("--n", type=int, default=None, help="number of positions (default 10^6)")
    p.add_argument("--repeat", type=int, default=3, help="timed repetitions (best is reported)")
    args = p.parse_args()
    n = args.n or (10**4 if args.quick else 10**6)
    c = _cases(n)
    t = solar.julian_day_from_unix(c["unix"])

    def ours():
        pos = solar.sun_position(
            t, c["lat"], c["lon"], elevation=c["elev"], pressure=c["pres"],
            temperature=c["temp"], delta_t=c["delta_t"],
        )  # fmt: skip
        return jax.block_until_ready(pos)

    t0 = time.perf_counter()
    pos = ours()
    first = time.perf_counter() - t0
    runs, cpu = [], []
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        pos = ours()
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    ours_s, ours_cpu = min(runs), min(cpu)

    index = pd.DatetimeIndex((c["unix"] * 1e9).astype(np.int64), tz="UTC")
    pv_runs, pv_cpu = [], []
    for _ in range(max(1, args.repeat if n <= 10**5 else 1)):
        t0, c0 = time.perf_counter(), time.process_time()
        ref = pvlib.solarposition.spa_python(
            index, c["lat"], c["lon"], altitude=c["elev"], pressure=c["pres"] * 100.0,
            temperature=c["temp"], delta_t=c["delta_t"], how="numpy",
        )  # fmt: skip
        pv_runs.append(time.perf_counter() - t0)
        pv_cpu.append(time.process_time() - c0)
    pv_s, pv_cpu_s = min(pv_runs), min(pv_cpu)

    dz = np.abs(np.asarray(pos.apparent_zenith) - ref["apparent_zenith"].to_numpy())
    daz = np.abs((np.asarray(pos.azimuth) - ref["azimuth"].to_numpy() + 180.0) % 360.0 - 180.0)
    z_ref = ref["zenith"].to_numpy()
    sin_z = np.sin(np.radians(z_ref))
    # The tests' azimuth criterion: a position difference d moves the azimuth by d / sin z.
    az_bad = int(np.sum((z_ref >= 1e-4) & (daz > np.maximum(1e-6, 2e-7 / sin_z))))
    load = os.getloadavg()
    print(f"device: {jax.devices()[0].platform}, N = {n}, load average {load[0]:.2f} "
          f"{load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")  # fmt: skip
    print(f"compile + first call: {first - ours_s:.2f} s (first call {first:.2f} s)")
    print(f"probeopt.solar: {ours_s:.4f} s  -> {n / ours_s:,.0f} positions/s")
    print(f"pvlib numpy:    {pv_s:.4f} s  -> {n / pv_s:,.0f} positions/s")
    print(f"speed ratio (pvlib time / ours): {pv_s / ours_s:.1f}x")
    print(
        f"CPU time, all threads: ours {ours_cpu:.4f} s, pvlib {pv_cpu_s:.4f} s "
        f"(ratio {pv_cpu_s / ours_cpu:.1f}x)"
    )
    print(f"max |Δ apparent zenith| = {dz.max():.2e} deg")
    print(
        f"max |Δ azimuth| = {daz.max():.2e} deg (max |Δaz|·sin z = {(daz * sin_z).max():.2e} deg; "
        f"{az_bad} cases above max(1e-6, 2e-7 / sin z))"
    )


if __name__ == "__main__":
    main()
