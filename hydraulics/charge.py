"""Charge circuit: fixed charge pump, charge relief to tank and a gas accumulator on line L."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param
from hydraulics.valves import smooth_positive

ATMOSPHERE_PA = 1.013e5


@dataclass(frozen=True)
class ChargeParams(Parameters):
    pump_displacement_m3: float = param(
        8e-6, "m^3/rev", "assumed, typical: charge pump about 30 % of the main displacement", ge=0.0
    )
    relief_setting_pa: float = param(
        22e5, "Pa", "DESIGN section 4: charge pressure 20-25 bar", gt=0.0
    )
    relief_conductance_m3_s_pa: float = param(
        6.7e-9, "m^3/(s Pa)", "assumed, typical: 40 L/min per bar of override", gt=0.0
    )
    relief_smoothing_pa: float = param(
        0.3e5, "Pa", "assumed: rounding of the cracking corner", gt=0.0
    )
    accumulator_gas_volume_m3: float = param(
        0.5e-3, "m^3", "assumed, typical: 0.5 L charge accumulator", gt=0.0
    )
    accumulator_precharge_pa: float = param(
        14e5, "Pa (gauge)", "assumed, typical: 65 % of charge pressure", gt=0.0
    )
    line_volume_m3: float = param(
        0.5e-3, "m^3", "assumed, typical: charge manifold and hoses", gt=0.0
    )


def charge_capacitance(
    p_l_pa: np.ndarray, charge: ChargeParams, bulk_modulus_pa: float
) -> np.ndarray:
    """C_L(p) = V_line / K + isothermal gas V0 p0 / p^2 (absolute), the gas only above precharge."""
    p_abs = np.maximum(np.asarray(p_l_pa) + ATMOSPHERE_PA, 0.2 * ATMOSPHERE_PA)
    p0_abs = charge.accumulator_precharge_pa + ATMOSPHERE_PA
    gas_on = 1.0 / (1.0 + np.exp(-(p_abs - p0_abs) / 0.2e5))
    gas = charge.accumulator_gas_volume_m3 * p0_abs / (p_abs * p_abs)
    return charge.line_volume_m3 / bulk_modulus_pa + gas_on * gas


def charge_supply_flow(p_l_pa: np.ndarray, speed_rev_s: float, charge: ChargeParams) -> np.ndarray:
    """Net flow into line L from the charge pump less the charge relief to tank."""
    relief = charge.relief_conductance_m3_s_pa * smooth_positive(
        np.asarray(p_l_pa) - charge.relief_setting_pa, charge.relief_smoothing_pa
    )
    return speed_rev_s * charge.pump_displacement_m3 - relief
