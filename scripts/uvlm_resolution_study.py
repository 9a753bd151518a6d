"""Resolution study of the UVLM hawkmoth cases (mjflap generate's production setting).

    python scripts/uvlm_resolution_study.py --output /work/uvlm-study [--json]
    python scripts/uvlm_resolution_study.py --quick      # two tiny meshes, a temp folder

Runs the paper29 ``base`` case (hawkmoth hover) at several chordwise x spanwise panel
counts and time steps per wingbeat, 5 wingbeats each with the last 3 kept, and prints
the kept-beat mean lift (lab +Z force) and aerodynamic power (eq 2.14) of the wing,
their change relative to the first (production) setting, the beat-to-beat scatter (largest
deviation of one kept beat's mean from the kept-beat mean) and the roughness
of the lift record (RMS of its content above the 10th wingbeat harmonic over its RMS
fluctuation: ~0.1 for the smooth production record, ~0.3 where the free wake goes
erratic).
Cases are written with :func:`mjflap.cases.uvlm.generate_case`, so a rerun into the
same folder is free.
Needs PteraSoftware (exits 0 with a note when it is missing).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from mjflap.cases.families import paper29
from mjflap.cases.uvlm import Resolution, generate_case, lift_roughness

#: (chordwise, spanwise, stations, steps per beat, max wake beats); the first is the
#: production mesh and step (production itself runs 6 wingbeats and keeps 4).
STUDY = [(6, 12, 7, 40, None), (4, 8, 5, 40, None), (6, 12, 7, 30, None),
         (6, 12, 7, 60, None), (8, 16, 9, 40, None), (8, 16, 9, 60, None)]
QUICK = [(3, 6, 4, 20, None), (4, 6, 4, 24, None)]


def study(settings, output: Path, beats: int = 5, kept: int = 3) -> list[dict]:
    """Run the base case at each setting; rows of means, changes and scatter."""
    base = paper29()[0]
    rows = []
    for nc, ns, st, spb, wake in settings:
        label = f"{nc}x{ns}_s{spb}" + (f"_w{wake:g}" if wake else "")
        res = Resolution(label, nc, ns, st, spb, beats, kept, wake)
        path = generate_case(base, res, output / label)
        meta = json.loads(path.read_text())["meta"]
        stats = meta["cycle_statistics"]
        lift = np.genfromtxt(path.with_suffix(".csv"), delimiter=",",
                             names=True)["right_force_z_N"]
        rough = lift_roughness(lift, kept)
        rows.append({"setting": label, "panels": nc * ns, "steps_per_beat": spb,
                     "max_wake_beats": wake, "roughness": rough,
                     "mean_lift_N": stats["mean_lift_N"],
                     "mean_power_W": stats["mean_power_W"], "lift_change": stats["lift_change"],
                     "power_change": stats["power_change"], "solver_s": meta["solver_wall_s"]})
    ref = rows[0]
    for r in rows:
        r["lift_vs_production"] = r["mean_lift_N"] / ref["mean_lift_N"] - 1
        r["power_vs_production"] = r["mean_power_W"] / ref["mean_power_W"] - 1
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--output", type=Path, help="folder of the study's cases (default: temp)")
    ap.add_argument("--quick", action="store_true", help="two tiny meshes, 3 wingbeats")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
    try:
        import pterasoftware  # noqa: F401
    except ImportError:
        print("PteraSoftware is not installed: nothing to study (pip install 'mjflap[uvlm]')")
        if args.json:
            print(json.dumps({"skipped": "pterasoftware not installed"}))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        out = args.output or Path(tmp)
        rows = (study(QUICK, out, beats=3, kept=2) if args.quick
                else study(STUDY, out))
    if args.json:
        print(json.dumps({"case": "paper29 base", "rows": rows}, indent=1))
        return 0
    print(f"{'setting':16s} {'lift mN':>8s} {'d lift':>7s} {'power mW':>9s} {'d power':>8s} "
          f"{'beat scatter L/P':>17s} {'rough':>6s} {'solver s':>9s}")
    for r in rows:
        print(f"{r['setting']:16s} {1e3 * r['mean_lift_N']:8.3f} "
              f"{100 * r['lift_vs_production']:+6.1f}% "
              f"{1e3 * r['mean_power_W']:9.3f} {100 * r['power_vs_production']:+7.1f}% "
              f"{100 * r['lift_change']:7.1f}% /{100 * r['power_change']:5.1f}% "
              f"{r['roughness']:6.2f} {r['solver_s']:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
