"""The check valve's flow at a known opening and pressure drop, against the orifice equation
written here: Q = C_d A_curtain sqrt(2 dp / rho), A_curtain = pi d h (h the poppet's lift, at
most h_max = d/4), with the laminar rounding near zero dp the valve documents,
sqrt(dp) -> dp / (dp^2 + p_lam^2)^(1/4). The compiled kernel's copy of the same law is held
equal to these functions by tests/test_batch.py."""

from __future__ import annotations

import math

import numpy as np

from hydraulics.circuit import N_STATES, HydraulicParams, flows
from hydraulics.fluid import density_ratio
from hydraulics.valves import check_valve_flow

P_CHARGE_PA = 20e5


def _orifice(lift_fraction: float, dp_pa: float) -> float:
    """The orifice equation, by hand, from the data sheet's numbers (HydraulicParams.pocv)."""
    cv, rho = HydraulicParams().pocv, HydraulicParams().fluid.density_kg_m3
    h = lift_fraction * cv.max_lift_fraction * cv.seat_diameter_m
    area = math.pi * cv.seat_diameter_m * h
    root = dp_pa / (dp_pa**2 + cv.laminar_pa**2) ** 0.25
    return cv.discharge_coefficient * area * math.sqrt(2.0 / rho) * root


def _check(got: float, want: float, what: str, limit: float = 1e-6) -> None:
    err = abs(got / want - 1.0)
    assert err < limit, (
        f"{what}: measured {got:.6g} m^3/s against {want:.6g} ({err:.3g}, limit {limit:g})"
    )


def test_poppet_alone_fully_open():
    """Charge 30 bar above the line: the spring (1 bar cracking, 2 bar to full lift) is far
    past full lift, so the curtain is pi d h_max."""
    hp = HydraulicParams()
    p_line = P_CHARGE_PA - 30e5
    retracted = -hp.pocv.pilot_clearance_fraction
    q = float(check_valve_flow(retracted, P_CHARGE_PA, p_line, hp.pocv, hp.fluid.density_kg_m3))
    _check(q, _orifice(1.0, 30e5), "fully open")


def test_poppet_alone_part_open():
    """Seat pressure 1.6 bar = cracking 1 bar + 0.3 of the 2 bar span: the poppet stands at
    0.3 of full lift (its spring balance) and passes 0.3 of the full curtain."""
    hp = HydraulicParams()
    dp = hp.pocv.cracking_pa + 0.3 * hp.pocv.spring_span_pa
    retracted = -hp.pocv.pilot_clearance_fraction
    q = float(
        check_valve_flow(retracted, P_CHARGE_PA, P_CHARGE_PA - dp, hp.pocv, hp.fluid.density_kg_m3)
    )
    _check(q, _orifice(0.3, dp), "spring balance at 0.3 lift")


def test_pilot_held_open_line_discharging():
    """The pilot piston at half stroke holds the poppet open against 40 bar of line pressure
    above the charge line: the line discharges through half the curtain (less the pin's
    compression, the spring's push p_span (y_p - y_chk) over the stop stiffness)."""
    hp = HydraulicParams()
    cv, rho = hp.pocv, hp.fluid.density_kg_m3
    p_line = P_CHARGE_PA + 40e5
    y_chk = (P_CHARGE_PA - p_line - cv.cracking_pa) / cv.spring_span_pa
    lift = 0.5 - cv.spring_span_pa * (0.5 - y_chk) / cv.stop_span_pa
    q = float(check_valve_flow(0.5, P_CHARGE_PA, p_line, cv, rho))
    _check(q, -_orifice(lift, 40e5), "pilot-held half open, reverse flow")
    # the circuit's flow balance carries it, as oil from the line (its density upstream)
    state = np.zeros(N_STATES)  # the reliefs' openings (the last states) closed
    state[:6] = [0.0, 150e5, p_line, P_CHARGE_PA, -0.1, 0.5]
    oil = flows(state, hp).pocv_l_to_b
    r_b = float(density_ratio(np.float64(p_line), hp.fluid))
    _check(float(oil), -_orifice(lift, 40e5) * r_b, "flows().pocv_l_to_b")
