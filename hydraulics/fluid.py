"""Hydraulic oil as an isothermal liquid with entrained air (the Simscape Fluids model).

Pressures in this package are gauge pressures (Pa above atmosphere), the paper's convention;
the gas law below needs absolute pressure, p_abs = p + p_atm.

The mixture is liquid (bulk modulus K_l) plus a small volume of undissolved air, alpha_g times
the liquid volume at atmospheric pressure, compressed isothermally. Per unit of oil mass, its
volume relative to the liquid's at atmosphere is

    v(p) = exp(-p / K_l) + alpha_g p_atm / p_abs

so the oil's density relative to atmosphere is r(p) = (1 + alpha_g) / v(p), and its effective
bulk modulus is

    K_eff(p) = r / (dr/dp) = v / (exp(-p / K_l) / K_l + alpha_g p_atm / p_abs^2)

which is K_l well above atmosphere and falls to zero as p_abs falls to zero (Simscape's
mixture bulk modulus with polytropic index 1). A chamber is an oil balance in this density:
what flows in and out is counted as volume at atmospheric density (``q = r(p_upstream) Q``),
what the chamber holds is its volume times r(p), and the pressure follows from
d(V r)/dt = sum q. No pressure is clamped, so no oil is created or destroyed; a chamber emptied
by a pump approaches vacuum smoothly because the gas expands and r(p) -> 0 there. (The step
keeps one guard against a linearised step overshooting vacuum, ``circuit.VACUUM_GUARD``; no
scenario reaches it.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param

ATMOSPHERE_PA = 1.013e5


@dataclass(frozen=True)
class FluidParams(Parameters):
    bulk_modulus_pa: float = param(
        1.2e9,
        "Pa",
        "DESIGN section 5 (Table 1 set): liquid with hose compliance, before entrained air",
        gt=1e7,
        le=3e9,
    )
    density_kg_m3: float = param(870.0, "kg/m^3", "ISO VG 46 mineral oil, typical", gt=500, lt=1500)
    entrained_air_ratio: float = param(
        0.005,
        "-",
        "Simscape Fluids isothermal liquid default: undissolved air 0.5 % of the liquid "
        "volume at atmosphere (typical 0.1-1 %)",
        ge=0.0,
        le=0.2,
    )


def density_ratio(p_pa: np.ndarray | float, fluid: FluidParams) -> np.ndarray:
    """r(p) = rho(p) / rho(p_atm) of the oil-air mixture (p gauge, p_abs > 0)."""
    p = np.asarray(p_pa, dtype=float)
    a = fluid.entrained_air_ratio
    gas = a * ATMOSPHERE_PA / (p + ATMOSPHERE_PA)
    return (1.0 + a) / (np.exp(-p / fluid.bulk_modulus_pa) + gas)


def density_ratio_slope(p_pa: np.ndarray | float, fluid: FluidParams) -> np.ndarray:
    """dr/dp [1/Pa]: the chamber compliance per unit volume, C = V dr/dp."""
    p = np.asarray(p_pa, dtype=float)
    a = fluid.entrained_air_ratio
    k = fluid.bulk_modulus_pa
    p_abs = p + ATMOSPHERE_PA
    e = np.exp(-p / k)
    v = e + a * ATMOSPHERE_PA / p_abs
    return (1.0 + a) * (e / k + a * ATMOSPHERE_PA / (p_abs * p_abs)) / (v * v)


def effective_bulk_modulus(p_pa: np.ndarray | float, fluid: FluidParams) -> np.ndarray:
    """K_eff(p) = r / (dr/dp): K_l well above atmosphere, towards zero near vacuum."""
    return density_ratio(p_pa, fluid) / density_ratio_slope(p_pa, fluid)


def flow_work_pa(p_pa: np.ndarray | float, fluid: FluidParams) -> np.ndarray:
    """phi(p) = integral from 0 to p of dp' / r(p') [J per m^3 of oil at atmospheric density]:
    the work a unit of oil carries at p (its enthalpy, isothermal), so that oil q passing from
    p_1 to p_2 through a throttle dissipates q (phi(p_1) - phi(p_2)), which is q (p_1 - p_2)
    where the oil is incompressible (r = 1)."""
    p = np.asarray(p_pa, dtype=float)
    a = fluid.entrained_air_ratio
    k = fluid.bulk_modulus_pa
    liquid = -k * np.expm1(-p / k)
    gas = a * ATMOSPHERE_PA * np.log1p(p / ATMOSPHERE_PA)
    return (liquid + gas) / (1.0 + a)


def stored_energy_density(p_pa: np.ndarray | float, fluid: FluidParams) -> np.ndarray:
    """e(p) = phi(p) r(p) - p [J/m^3]: the energy the mixture stores by compression per unit of
    chamber volume (zero at atmosphere), so that a chamber of volume V at p holds V e(p) and
    d(V e)/dt = phi (oil in) - p dV/dt."""
    return flow_work_pa(p_pa, fluid) * density_ratio(p_pa, fluid) - np.asarray(p_pa, dtype=float)
