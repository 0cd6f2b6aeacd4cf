"""Over-centre variable-displacement pump with closed-loop displacement control.

Displacement V is in m^3 per revolution (the paper's cc/rev times 1e-6); positive V delivers from
line B into line A (lifting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class PumpParams(Parameters):
    displacement_max_m3: float = param(
        28e-6, "m^3/rev", "DESIGN section 5: 28 cm^3/rev lift pump", gt=0.0, le=1e-3
    )
    speed_rev_s: float = param(
        2800.0 / 60.0, "rev/s", "DESIGN section 5: 2800 rpm engine-driven", gt=0.0, le=200.0
    )
    tau_s: float = param(
        0.030, "s", "Table 1: pump pole 5.3 Hz (tau_p = 1 / (2 pi 5.3 Hz))", gt=0.0, le=1.0
    )
    swash_rate_max_per_s: float = param(
        10.0,
        "V_max/s",
        "assumed, typical: full swash swing limited to 0.1 s by the control valve",
        gt=0.0,
    )
    cross_port_leakage_m3_s_pa: float = param(
        3.4e-12,
        "m^3/(s Pa)",
        "DESIGN section 5: lumped K_Li 4.4e-12 less 1.0e-12 piston seals",
        ge=0.0,
        le=1e-9,
    )


def displacement_rate(disp_m3: np.ndarray, disp_cmd_m3: np.ndarray, pump: PumpParams) -> np.ndarray:
    """dV/dt = (V_d - V) / tau_p (paper, pump model), V_d saturated, slew-rate limited."""
    vmax = pump.displacement_max_m3
    cmd = np.clip(disp_cmd_m3, -vmax, vmax)
    rate_max = pump.swash_rate_max_per_s * vmax
    return np.clip((cmd - disp_m3) / pump.tau_s, -rate_max, rate_max)


def delivered_flow(disp_m3: np.ndarray, dp_pa: np.ndarray, pump: PumpParams) -> np.ndarray:
    """Flow from line B to line A through the pump: Q = n V (Eq. 9) less cross-port leakage."""
    return pump.speed_rev_s * disp_m3 - pump.cross_port_leakage_m3_s_pa * dp_pa
