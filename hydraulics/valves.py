"""Pilot-operated check valves (POCV) to the charge line, and pressure-relief valves.

Quasi-static smoothed characteristics as in Hopsan's and Simscape's POCV, plus a first-order
poppet lag: the pilot-damped poppet of DESIGN section 4, item 4, which sets the limit-cycle
amplitude.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class CheckValveParams(Parameters):
    pilot_ratio: float = param(
        3.5, "-", "DESIGN section 4: pilot ratio about 3.5 (Hopsan POCV)", gt=0.0, le=20.0
    )
    cracking_pa: float = param(1.0e5, "Pa", "DESIGN section 4: cracking about 1 bar", ge=0.0)
    opening_span_pa: float = param(
        2.0e5, "Pa", "assumed, typical: control pressure from cracking to full open", gt=0.0
    )
    flow_coefficient_m3_s_sqrt_pa: float = param(
        2.2e-6, "m^3/(s Pa^0.5)", "assumed, typical: 60 L/min at 2 bar fully open", gt=0.0
    )
    laminar_pa: float = param(
        0.2e5, "Pa", "assumed: turbulent-to-laminar transition of the orifice law", gt=0.0
    )
    poppet_tau_s: float = param(
        0.020, "s", "DESIGN section 4, item 4: pilot-damped poppet, 20 ms", gt=0.0, le=1.0
    )


@dataclass(frozen=True)
class ReliefValveParams(Parameters):
    setting_pa: float = param(
        210e5, "Pa", "DESIGN section 4: relief A->L and B->L at 210 bar", gt=0.0
    )
    conductance_m3_s_pa: float = param(
        1.3e-9, "m^3/(s Pa)", "assumed, typical: 80 L/min at 10 bar override", gt=0.0
    )
    smoothing_pa: float = param(1.0e5, "Pa", "assumed: rounding of the cracking corner", gt=0.0)


def smooth_positive(x: np.ndarray, width: float) -> np.ndarray:
    """A C1 ramp max(x, 0) rounded over ``width`` (softplus form, exact far from zero)."""
    x = np.asarray(x)
    return width * np.logaddexp(0.0, x / width)


def smoothstep(z: np.ndarray) -> np.ndarray:
    """0 below 0, 1 above 1, C1 cubic between."""
    z = np.clip(z, 0.0, 1.0)
    return z * z * (3.0 - 2.0 * z)


def orifice_flow(dp_pa: np.ndarray, coefficient: float, laminar_pa: float) -> np.ndarray:
    """Q = k sign(dp) sqrt|dp|, regularised to laminar below ``laminar_pa`` (no infinite slope)."""
    dp = np.asarray(dp_pa)
    return coefficient * dp / np.sqrt(np.sqrt(dp * dp + laminar_pa * laminar_pa))


def check_valve_target_opening(
    p_line_pa: np.ndarray, p_pilot_pa: np.ndarray, p_charge_pa: np.ndarray, cv: CheckValveParams
) -> np.ndarray:
    """Steady poppet opening (0 closed .. 1 open) of the POCV from charge line into a line.

    Poppet balance: charge pressure under the seat opens it against the line pressure; the
    pilot piston (area ratio k) pushed by the opposite line, drained to the charge line, lifts it:
    p_ctrl = (p_L - p_line) + k max(p_pilot - p_L, 0); open once p_ctrl exceeds cracking.
    """
    p_ctrl = (p_charge_pa - p_line_pa) + cv.pilot_ratio * smooth_positive(
        p_pilot_pa - p_charge_pa, 0.1 * cv.opening_span_pa
    )
    return smoothstep((p_ctrl - cv.cracking_pa) / cv.opening_span_pa)


def check_valve_flow(
    opening: np.ndarray, p_charge_pa: np.ndarray, p_line_pa: np.ndarray, cv: CheckValveParams
) -> np.ndarray:
    """Flow from the charge line into the line (negative: line discharging into charge)."""
    return np.clip(opening, 0.0, 1.0) * orifice_flow(
        p_charge_pa - p_line_pa, cv.flow_coefficient_m3_s_sqrt_pa, cv.laminar_pa
    )


def relief_flow(p_in_pa: np.ndarray, p_out_pa: np.ndarray, rv: ReliefValveParams) -> np.ndarray:
    """Flow through a relief valve once p_in - p_out exceeds its setting (smoothed corner)."""
    over = np.asarray(p_in_pa) - np.asarray(p_out_pa) - rv.setting_pa
    return rv.conductance_m3_s_pa * smooth_positive(over, rv.smoothing_pa)
