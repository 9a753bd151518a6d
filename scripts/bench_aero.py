"""Speed of the aerodynamic core.

    python scripts/bench_aero.py [--json] [--trials 100000] [--quick]

1. One tethered hawkmoth wingbeat, 1000 samples, both wings (BEM coefficients),
   target <= 200 us: ``aero.tethered`` (kinematics sampling + loads; the left wing
   as the mirror image of the right, exact for symmetric kinematics), the same with
   the left wing evaluated on its own (``left=`` given), and the loads alone from
   precomputed T_w-g and rates; beside a baseline measured in the same run (numpy
   sin of the same 1000 samples, for scale): ``tethered_over_baseline``.
2. The fig 9 sub-sampling protocol: 10^5 trials x 19 subset sizes (K = 5..23)
   over the 29 cases of the §2.3 variant family, whose "high-fidelity" loads are
   BEM-generated with 5 % seeded noise (a stand-in: the speed is what is measured);
   wall and CPU seconds in this process (target <= 15 s), then the same on a
   warmed ``--workers``-process Dask LocalCluster, with ``fig9_dask_identical``
   (the two runs' metrics equal bit for bit).

``--quick`` runs the same code at a tiny size (few timing repeats, 200 trials):
a smoke test of the script, seconds, numbers not for reporting. Nothing is
written anywhere; the results go to stdout.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np

from mjflap.cases import fitting, validation
from mjflap.cases.loading import synthetic_case
from mjflap.constants import AIR_DENSITY
from mjflap.core import aero, coefficients, kinematics
from mjflap.core.wing import hawkmoth_planform

FULL_TRIALS = 100_000
QUICK_TRIALS = 200


def best_of(fn: Callable[[], object], repeat: int = 7, number: int = 50) -> float:
    """Best mean time of ``fn()`` over ``repeat`` runs of ``number`` calls [s]."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def wingbeat_timings(repeat: int, number: int) -> dict:
    """Part 1: one tethered wingbeat and its baseline, [us]."""
    cs = coefficients.bem(hawkmoth_planform(), AIR_DENSITY)
    kin = kinematics.preset("hawkmoth-hover")
    state = kin.sample(1000)
    rot, om, dom = state.rotation, state.angular_velocity, state.angular_acceleration
    weights = aero.StripWeights.from_planform(cs.planform)

    def timed(fn: Callable[[], object]) -> float:
        return best_of(fn, repeat, number) * 1e6

    out = {
        "baseline_numpy_sin_1000_us": timed(lambda: np.sin(state.time)),
        "tethered_wingbeat_us": timed(lambda: aero.tethered(cs, kin)),
        "tethered_wingbeat_left_wing_separately_us": timed(
            lambda: aero.tethered(cs, kin, left=kin)),
        "loads_one_wing_from_state_arrays_us": timed(lambda: aero.evaluate(
            cs, rot, om, dom, state.rates[2], state.accelerations[2], weights=weights)),
        "target_us": 200.0,
    }
    out["tethered_over_baseline"] = (out["tethered_wingbeat_us"]
                                     / out["baseline_numpy_sin_1000_us"])
    return out


def fig9_timing(trials: int, workers: int = 2) -> dict:
    """Part 2: the fig 9 protocol on the 29-case variant family."""
    cs = coefficients.bem(hawkmoth_planform(), AIR_DENSITY)
    variants = list(kinematics.variant_family())
    cases = [fitting.prepare(synthetic_case(k, cs, cycles=1, noise=0.05, seed=i))
             for i, k in enumerate(variants)]
    sizes = list(range(5, 24))
    validation.subsample(cases, sizes[:1], 10, seed=1)  # compile / load the kernel first
    t0, c0 = time.perf_counter(), time.process_time()
    res = validation.subsample(cases, sizes, trials, seed=1)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {
        "fig9_cases": len(cases),
        "fig9_trials_per_size": trials,
        "fig9_subset_sizes": len(sizes),
        "fig9_seconds": wall,
        "fig9_cpu_seconds": cpu,
        "fig9_target_seconds": 15.0,
        "fig9_median_force_error_K5_K23": [float(np.nanmedian(res.force_error[5])),
                                           float(np.nanmedian(res.force_error[23]))],
    }
    out.update(fig9_dask(cases, sizes, trials, res, workers))
    return out


def fig9_dask(cases: list, sizes: list[int], trials: int, serial, workers: int) -> dict:
    """Part 2 again on a warmed ``workers``-process Dask LocalCluster (mjflap.batch)."""
    import logging

    from distributed import Client, LocalCluster

    from mjflap.batch.engine import Engine, local_worker_environment

    with local_worker_environment():
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        engine = Engine(client=client)
        validation.subsample(cases, sizes[:2], 10, seed=1, mapper=engine)  # warm the workers
        t0 = time.perf_counter()
        res = validation.subsample(cases, sizes, trials, seed=1, mapper=engine)
        wall = time.perf_counter() - t0
    same = all(np.array_equal(getattr(serial, m)[k], getattr(res, m)[k], equal_nan=True)
               for m in ("force_error", "power_error", "cycle_mean_force_pcc",
                         "cycle_mean_power_pcc") for k in sizes)
    return {"fig9_dask_workers": workers, "fig9_dask_seconds": wall,
            "fig9_dask_identical": bool(same)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--trials", type=int, default=None,
                    help=f"fig 9 trials per subset size (default {FULL_TRIALS}, "
                         f"{QUICK_TRIALS} with --quick)")
    ap.add_argument("--workers", type=int, default=2,
                    help="Dask LocalCluster workers of the distributed fig 9 run (default 2)")
    ap.add_argument("--quick", action="store_true",
                    help="tiny size (seconds): checks that the script runs")
    args = ap.parse_args(argv)
    trials = args.trials or (QUICK_TRIALS if args.quick else FULL_TRIALS)
    repeat, number = (2, 5) if args.quick else (7, 50)
    out = wingbeat_timings(repeat, number)
    out.update(fig9_timing(trials, args.workers))
    out["quick"] = bool(args.quick)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k:45s} {v}")


if __name__ == "__main__":
    main()
