"""Wall time of the default averaged hover trim (target <= 1 s), of the
averaged stability model, and of the periodic-orbit trim in MuJoCo plus its
Floquet analysis (target <= 60 s on 2 cores).
Run: /work/venv/bin/python scripts/bench_trim.py"""

from __future__ import annotations

import statistics
import time

from mjflap.constants import AIR_DENSITY
from mjflap.core import coefficients
from mjflap.core.wing import hawkmoth_planform
from mjflap.flight import floquet, orbit, stability, trim
from mjflap.sim.morphology import hawkmoth_morphology


def main() -> None:
    morph = hawkmoth_morphology()
    for name in ("bem", "ciqsm-musca"):
        cs = coefficients.load(name, planform=hawkmoth_planform(), density=AIR_DENSITY)
        trim.trim(cs, morph)  # warm-up (numba, caches)
        trim.cached_hover_kinematics.cache_clear()
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            r = trim.trim(cs, morph)
            times.append(time.perf_counter() - t0)
            trim.cached_hover_kinematics.cache_clear()
        print(f"{name:12s} trim: median {statistics.median(times):.3f} s, max "
              f"{max(times):.3f} s (target <= 1 s), nfev {r.nfev}, converged {r.converged}, "
              f"residuals {r.residual_N:.2e} N {r.residual_Nm:.2e} N m")
        t0 = time.perf_counter()
        stability.averaged_stability(cs, morph, trim_result=r)
        print(f"{name:12s} averaged stability (after trim): {time.perf_counter() - t0:.3f} s")
        bench_periodic(cs, r)


def bench_periodic(cs, averaged) -> None:
    """Periodic trim (shooting in MuJoCo) + Floquet analysis, from the averaged trim."""
    t0 = time.perf_counter()
    po = orbit.periodic_trim(cs, averaged=averaged)
    t1 = time.perf_counter()
    fl = floquet.floquet(po)
    t2 = time.perf_counter()
    worst = max(abs(v) / orbit.TOLERANCES[k] for k, v in po.residuals.items())
    print(f"{cs.name:12s} periodic trim: {t1 - t0:.3f} s ({po.iterations} Newton "
          f"iterations, {po.beats_simulated} wingbeats simulated, converged "
          f"{po.converged}, worst residual/tolerance {worst:.2e}); Floquet: {t2 - t1:.3f} s "
          f"({fl.beats_simulated} wingbeats); total {t2 - t0:.3f} s (target <= 60 s)")
    print(f"{'':12s} multipliers |mu|: "
          + ", ".join(f"{abs(m):.4f}" for m in fl.multipliers))


if __name__ == "__main__":
    main()
