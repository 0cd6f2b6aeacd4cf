"""Charge circuit: fixed charge pump, charge relief to tank, a gas accumulator on line L.

The charge line holds oil in its hoses (mixture density, :mod:`hydraulics.fluid`) and in the
accumulator, whose gas (precharge p_0, volume V_0, isothermal) is compressed once p_L exceeds
p_0: oil volume V_0 (1 - p_0 / p_abs), rounded over 1 % of V_0 where the bladder lifts off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.fluid import ATMOSPHERE_PA, FluidParams, density_ratio, density_ratio_slope
from hydraulics.parameters import Parameters, param
from hydraulics.valves import smooth_positive

# Rounding of the accumulator's oil volume where the bladder lifts off, as a fraction of V_0.
BLADDER_ROUNDING = 0.01

# DC sizing rule: the charge pump covers the rod-side make-up (1 - alpha) Q_max with a margin
# for the pump's case drain (hydraulics.pump, 1.6 L/min at 210 bar) and its wear.
CHARGE_MARGIN = 1.25


@dataclass(frozen=True)
class ChargeParams(Parameters):
    pump_displacement_m3: float = param(
        12.6e-6,
        "m^3/rev",
        "sizing rule (1 - alpha) V_max x 1.25: the rod-side make-up flow of a full-speed raise "
        "plus 25 % for case drain and wear (DESIGN section 4: more than 10 cm^3/rev)",
        ge=0.0,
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


def sized_charge_displacement_m3(
    displacement_max_m3: float, area_ratio: float, margin: float = CHARGE_MARGIN
) -> float:
    """The charge displacement the sizing rule asks for: (1 - alpha) V_max x margin."""
    return (1.0 - area_ratio) * displacement_max_m3 * margin


def accumulator_oil_m3(p_l_pa: np.ndarray, charge: ChargeParams) -> np.ndarray:
    """Oil held in the accumulator at p_L: V_0 (1 - p_0 / p_abs) above precharge, else 0."""
    p_abs = np.asarray(p_l_pa, dtype=float) + ATMOSPHERE_PA
    p0_abs = charge.accumulator_precharge_pa + ATMOSPHERE_PA
    w = BLADDER_ROUNDING
    return charge.accumulator_gas_volume_m3 * smooth_positive(1.0 - p0_abs / p_abs, w)


def accumulator_compliance(p_l_pa: np.ndarray, charge: ChargeParams) -> np.ndarray:
    """d(accumulator oil)/dp [m^3/Pa]."""
    p_abs = np.asarray(p_l_pa, dtype=float) + ATMOSPHERE_PA
    p0_abs = charge.accumulator_precharge_pa + ATMOSPHERE_PA
    u = (1.0 - p0_abs / p_abs) / BLADDER_ROUNDING
    on = 0.5 * (1.0 + np.tanh(0.5 * u))  # the logistic function, overflow-free
    return charge.accumulator_gas_volume_m3 * on * p0_abs / (p_abs * p_abs)


def charge_line_oil_m3(p_l_pa: np.ndarray, charge: ChargeParams, fluid: FluidParams) -> np.ndarray:
    """Oil in the charge line and accumulator, as volume at atmospheric density."""
    return charge.line_volume_m3 * density_ratio(p_l_pa, fluid) + accumulator_oil_m3(p_l_pa, charge)


def charge_capacitance(p_l_pa: np.ndarray, charge: ChargeParams, fluid: FluidParams) -> np.ndarray:
    """C_L(p) = d(charge line oil)/dp: hoses (mixture) plus the accumulator's gas."""
    return charge.line_volume_m3 * density_ratio_slope(p_l_pa, fluid) + accumulator_compliance(
        p_l_pa, charge
    )


def charge_relief_flow(p_l_pa: np.ndarray, charge: ChargeParams) -> np.ndarray:
    """Flow from line L to tank through the charge relief (volumetric, smoothed corner)."""
    return charge.relief_conductance_m3_s_pa * smooth_positive(
        np.asarray(p_l_pa) - charge.relief_setting_pa, charge.relief_smoothing_pa
    )


def charge_pump_flow(speed_rev_s: float, charge: ChargeParams) -> float:
    """Charge pump delivery from the tank (atmosphere, so the same in volume and in oil)."""
    return speed_rev_s * charge.pump_displacement_m3
