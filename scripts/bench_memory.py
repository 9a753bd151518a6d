"""Memory of a logged flight against its length (issue 10, item 4).

    python scripts/bench_memory.py [--short 10] [--long 1000] [--json] [--quick]

Peak resident memory (``VmHWM`` of /proc/self/status, else
``resource.getrusage``) of ``mjflap fly --wingbeats N --log FILE`` for a short
and a long flight, each in a fresh process, logs in a temporary folder
(removed). The flight streams its rows through a bounded recording window
(``Simulation.keep_trajectory`` False; the log drains it per chunk, the
summary statistics are running sums: :class:`mjflap.sim.trajectory.FlightSummary`),
so the long flight's peak should be within ``--limit`` (1.5) times the short
one's. For contrast the same long flight with ``--save`` (the whole
trajectory kept, as before streaming) is measured too unless ``--no-keep``.
Exit status 1 when the ratio exceeds the limit. ``--quick``: 2 against 40
wingbeats, no ``--save`` run and no warm-up run (CI, seconds).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys
from mjflap.cli import main
rc = main(sys.argv[1:])
hwm = None
try:
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            hwm = int(line.split()[1]) * 1024
except OSError:
    pass
if hwm is None:
    hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print("BENCH_MEMORY " + json.dumps({"rc": rc, "peak_rss_bytes": hwm}))
"""


def peak(args: list[str]) -> dict:
    """Peak RSS [bytes] and exit status of ``mjflap`` ``args`` in a fresh process."""
    p = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True,
                       check=False)
    for line in p.stdout.splitlines():
        if line.startswith("BENCH_MEMORY "):
            return json.loads(line.split(" ", 1)[1])
    raise RuntimeError(f"mjflap {' '.join(args)} failed ({p.returncode}): {p.stderr[-2000:]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--short", type=float, default=10.0, help="wingbeats of the baseline flight")
    ap.add_argument("--long", type=float, default=1000.0, help="wingbeats of the long flight")
    ap.add_argument("--limit", type=float, default=1.5, help="allowed peak ratio long / short")
    ap.add_argument("--no-keep", action="store_true", help="skip the --save (kept) contrast")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="2 against 40 wingbeats, no --save")
    a = ap.parse_args(argv)
    if a.quick:
        a.short, a.long, a.no_keep = 2.0, 40.0, True
    out: dict = {"short_wingbeats": a.short, "long_wingbeats": a.long, "limit": a.limit}
    with tempfile.TemporaryDirectory() as tmp:
        def fly(n: float, name: str, *extra: str) -> dict:
            return peak(["fly", "--wingbeats", repr(n), "--no-progress", "--json",
                         "--log", str(Path(tmp) / f"{name}.mcap"), *extra])

        if not a.quick:
            fly(a.short, "warm")  # compile caches filled before anything is measured
        short = fly(a.short, "short")
        long = fly(a.long, "long")
        out["short_peak_rss_MB"] = short["peak_rss_bytes"] / 1e6
        out["long_peak_rss_MB"] = long["peak_rss_bytes"] / 1e6
        out["ratio"] = long["peak_rss_bytes"] / short["peak_rss_bytes"]
        if not a.no_keep:
            kept = fly(a.long, "kept", "--save", str(Path(tmp) / "kept.npz"))
            out["long_kept_peak_rss_MB"] = kept["peak_rss_bytes"] / 1e6
            out["kept_ratio"] = kept["peak_rss_bytes"] / short["peak_rss_bytes"]
    out["ok"] = bool(out["ratio"] <= a.limit and short["rc"] == 0 and long["rc"] == 0)
    if a.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"peak RSS, logged flight: {a.short:g} wingbeats {out['short_peak_rss_MB']:.1f} MB, "
              f"{a.long:g} wingbeats {out['long_peak_rss_MB']:.1f} MB: ratio "
              f"{out['ratio']:.3f} (limit {a.limit:g})")
        if "kept_ratio" in out:
            print(f"  the same {a.long:g} wingbeats with --save (trajectory kept): "
                  f"{out['long_kept_peak_rss_MB']:.1f} MB, ratio {out['kept_ratio']:.2f}")
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
