"""Regenerate the built-in CIQSM coefficient sets in mjflap/data/coefficients/
by least-squares fits (eq 2.10-2.13) to the packaged WABBIT CFD cases.

    python scripts/fit_builtin_coefficients.py

Each file records its source cases, skipped cycles and fit residuals.
"""

from __future__ import annotations

from pathlib import Path

from mjflap.cases.fitting import fit_cases
from mjflap.cases.wabbit import builtin_case

BUMBLEBEE = "bumblebee_forward"
MUSCA = ("musca_phi129.76_phim10.34_dTau0.00", "musca_phi120.00_phim20.00_dTau0.05")
SETS = {
    "ciqsm-bumblebee": (BUMBLEBEE,),
    "ciqsm-musca": MUSCA,
    "ciqsm-wabbit": (BUMBLEBEE, *MUSCA),
}


def main() -> None:
    out = Path(__file__).resolve().parents[1] / "mjflap" / "data" / "coefficients"
    out.mkdir(parents=True, exist_ok=True)
    for name, cases in SETS.items():
        cs = fit_cases([builtin_case(c) for c in cases], skip_cycles=1, name=name)
        cs.save(out / f"{name}.json")
        print(f"{name}: {', '.join(cases)} -> {out / (name + '.json')}")


if __name__ == "__main__":
    main()
