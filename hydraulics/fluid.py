"""Hydraulic oil: bulk modulus with a cavitation floor.

Pressures in this package are gauge pressures (Pa above atmosphere), the paper's convention.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class FluidParams(Parameters):
    bulk_modulus_pa: float = param(
        1.2e9,
        "Pa",
        "DESIGN section 5 (Table 1 set); effective, with hose compliance",
        gt=1e7,
        le=3e9,
    )
    density_kg_m3: float = param(870.0, "kg/m^3", "ISO VG 46 mineral oil, typical", gt=500, lt=1500)
    vapour_pressure_pa: float = param(
        -0.95e5,
        "Pa (gauge)",
        "assumed, typical: 0.05 bar absolute, gas release floor",
        ge=-1.013e5,
        lt=0.0,
    )
    cavitation_knee_pa: float = param(
        1.0e5,
        "Pa",
        "assumed, typical: width over which entrained air softens the oil",
        gt=0.0,
        le=1e6,
    )


def effective_bulk_modulus(p_pa: np.ndarray | float, fluid: FluidParams) -> np.ndarray:
    """K_eff(p): the full bulk modulus well above the floor, falling towards it near vapour.

    The factor 1 - exp(-(p - p_v)/p_knee) makes the chamber compliance grow without bound at
    the vapour pressure, so the pressure approaches the floor but does not cross it.
    """
    over = np.maximum(np.asarray(p_pa) - fluid.vapour_pressure_pa, 0.0)
    return fluid.bulk_modulus_pa * np.maximum(-np.expm1(-over / fluid.cavitation_knee_pa), 1e-3)
