"""Single-rod lift cylinders (two in parallel, sharing their lines) and their chambers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param, whole


@dataclass(frozen=True)
class CylinderParams(Parameters):
    bore_m: float = param(0.0635, "m", "DESIGN section 5: 2.5 in bore", gt=0.0, le=0.5)
    rod_m: float = param(0.0381, "m", "DESIGN section 5: 1.5 in rod", gt=0.0, le=0.5)
    count: int = whole(2, "-", "two lift cylinders in parallel", ge=1, le=4)
    stroke_m: float = param(
        0.63, "m", "DESIGN section 5 (H); equals the MJCF tendon range", gt=0.0, le=3.0
    )
    dead_volume_m3: float = param(
        0.05e-3,
        "m^3",
        "assumed, typical: ports and end-cushion volume per side, both cylinders",
        gt=0.0,
    )
    line_volume_m3: float = param(
        1.0e-3, "m^3", "DESIGN section 5: V_line 1.0 L per side (hoses and pump ports)", gt=0.0
    )
    internal_leakage_m3_s_pa: float = param(
        1.0e-15,
        "m^3/(s Pa)",
        "assumed, typical: a new PTFE piston seal, 'virtually leak-free' in seal makers' "
        "catalogues; about 1 mL/min at 200 bar",
        ge=0.0,
        le=1e-9,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rod_m >= self.bore_m:
            raise ValueError(
                f"CylinderParams.rod_m={self.rod_m!r} must be smaller than bore_m={self.bore_m!r} "
                "(area ratio alpha must lie in (0, 1))"
            )

    @property
    def piston_area_m2(self) -> float:
        """A_p of all cylinders together."""
        return self.count * math.pi / 4.0 * self.bore_m**2

    @property
    def area_ratio(self) -> float:
        """alpha = (A_p - A_r) / A_p (Eq. 2)."""
        return 1.0 - (self.rod_m / self.bore_m) ** 2


def chamber_volumes(x_m: np.ndarray, cyl: CylinderParams) -> tuple[np.ndarray, np.ndarray]:
    """Oil volumes on the A (cap) and B (rod) side including lines, at piston position x.

    Eq. 7-8 evaluate these at mid-stroke; the truth uses the actual position.
    """
    x = np.clip(x_m, 0.0, cyl.stroke_m)
    a_p = cyl.piston_area_m2
    base = cyl.line_volume_m3 + cyl.dead_volume_m3
    return base + a_p * x, base + cyl.area_ratio * a_p * (cyl.stroke_m - x)


def hydraulic_capacitances_mid_stroke(
    cyl: CylinderParams, bulk_modulus_pa: float
) -> tuple[float, float]:
    """C_HA, C_HB of Eq. 7-8 (mid-stroke)."""
    a_p = cyl.piston_area_m2
    c_a = (cyl.line_volume_m3 + a_p * cyl.stroke_m / 2.0) / bulk_modulus_pa
    c_b = (cyl.line_volume_m3 + cyl.area_ratio * a_p * cyl.stroke_m / 2.0) / bulk_modulus_pa
    return c_a, c_b
