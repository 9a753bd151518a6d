"""Speed of the aerodynamic core (issue: aerodynamic core, item 10).

    python scripts/bench_aero.py [--json] [--trials 100000]

1. One tethered hawkmoth wingbeat, 1000 samples, both wings (BEM coefficients),
   target <= 200 us: ``aero.tethered`` (kinematics sampling + loads; the left wing
   as the mirror image of the right, exact for symmetric kinematics), the same with
   the left wing evaluated on its own (``left=`` given), and the loads alone from
   precomputed T_w-g and rates; beside a baseline measured in the same run (numpy
   sin of the same 1000 samples, for scale).
2. The fig 9 sub-sampling protocol: 10^5 trials x 19 subset sizes (K = 5..23)
   over the 29 cases of the §2.3 variant family, whose "high-fidelity" loads are
   BEM-generated with 5 % seeded noise (a stand-in: the speed is what is measured).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mjflap.cases import fitting, validation
from mjflap.cases.case import synthetic_case
from mjflap.constants import AIR_DENSITY
from mjflap.core import aero, coefficients, kinematics
from mjflap.core.wing import hawkmoth_planform


def best_of(fn, repeat: int = 7, number: int = 50) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--trials", type=int, default=100_000)
    args = ap.parse_args()
    cs = coefficients.bem(hawkmoth_planform(), AIR_DENSITY)
    kin = kinematics.preset("hawkmoth-hover")
    state = kin.sample(1000)
    rot, om, dom = state.rotation, state.angular_velocity, state.angular_acceleration
    weights = aero.StripWeights.from_planform(cs.planform)
    out = {
        "baseline_numpy_sin_1000_us": best_of(lambda: np.sin(state.time)) * 1e6,
        "tethered_wingbeat_us": best_of(lambda: aero.tethered(cs, kin)) * 1e6,
        "tethered_wingbeat_left_wing_separately_us": best_of(
            lambda: aero.tethered(cs, kin, left=kin)) * 1e6,
        "loads_one_wing_from_state_arrays_us": best_of(lambda: aero.evaluate(
            cs, rot, om, dom, state.rates[2], state.accelerations[2], weights=weights)) * 1e6,
        "target_us": 200.0,
    }
    out["tethered_over_baseline"] = (out["tethered_wingbeat_us"]
                                     / out["baseline_numpy_sin_1000_us"])
    variants = list(kinematics.variant_family())
    cases = [fitting.prepare(synthetic_case(k, cs, cycles=1, noise=0.05, seed=i))
             for i, k in enumerate(variants)]
    sizes = list(range(5, 24))
    t0 = time.perf_counter()
    res = validation.subsample(cases, sizes, args.trials, seed=1)
    out["fig9_cases"] = len(cases)
    out["fig9_trials_per_size"] = args.trials
    out["fig9_subset_sizes"] = len(sizes)
    out["fig9_seconds"] = time.perf_counter() - t0
    out["fig9_median_force_error_K5_K23"] = [float(np.nanmedian(res.force_error[5])),
                                             float(np.nanmedian(res.force_error[23]))]
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k:45s} {v}")


if __name__ == "__main__":
    main()
