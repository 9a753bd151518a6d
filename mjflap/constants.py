"""Physical constants and the paper's moth, each once, with its source. SI units.

Every module that needs one of these imports it from here; the values are the
ones every number in the README was computed with.
"""

from __future__ import annotations

__all__ = ["AIR_DENSITY", "AIR_VISCOSITY", "GRAVITY", "PAPER_MOTH_MASS"]

#: Sea-level air density [kg/m^3]: ICAO / ISO 2533:1975 International Standard
#: Atmosphere at 15 degC, 101 325 Pa (1.2250 kg/m^3).
AIR_DENSITY = 1.225

#: Dynamic viscosity of air [Pa s], ISA sea level to two digits (ISO 2533:1975
#: gives 1.7894e-5 Pa s at 15 degC); it enters only the Reynolds numbers that
#: are reported, never the loads.
AIR_VISCOSITY = 1.8e-5

#: Gravitational acceleration [m/s^2], the customary 9.81 of flight-mechanics
#: work (standard gravity is 9.80665, CGPM 1901; the 0.03 % difference is far
#: below every tolerance here).
GRAVITY = 9.81

#: Total mass of the hovering hawkmoth of the paper's section 4 [kg]: 1579 mg,
#: Nakata, Liu & Bomphrey (2015) section 4, citing Willmott & Ellington (1997).
PAPER_MOTH_MASS = 1.579e-3
