"""Pilot-operated check valves (POCV) from the charge line into each line, and relief valves.

The POCV is a poppet on a seat (area A_s) held by a spring (preload = cracking pressure p_cr
on the seat, rate = p_span per full lift h_max), and a pilot piston (area k A_s, k the pilot
ratio) that pushes the poppet open. The piston's chamber is fed from the opposite line through
a throttle-check: a damping orifice slows the piston going out, a free-flow check lets it back
fast. Its back side is drained to the charge line L. Lifts are fractions of h_max.

Poppet (massless: its spring-mass period, about 1 ms, is short against the pilot's filling
time). Alone, it stands where the seat pressure balances the spring, the check function:

    y_chk = (p_L - p_line - p_cr) / p_span

The piston (stroke -g .. 1, a clearance g before its pin meets the poppet) carries the poppet
once it stands beyond y_chk; the poppet's lift is y = max(y_chk, y_p) (rounded). To lift a
seated poppet the pin must first press it with the whole seating force. The piston is massless
too, so its chamber pressure balances the poppet's push F_c and its end stops:

    k (p_x - p_L) = F_c(y_p) + F_stop(y_p),   F_c = p_span (y_p - y_chk) once lifted

and it moves as fast as oil reaches its chamber (swept volume V_x = k A_s h_max per full lift):

    dy_p/dt = Q_pilot(p_pilot - p_x) / V_x,   Q_pilot = G_orifice f(dp) + G_check f(min(dp, 0))

with f the orifice law (sqrt, laminar near zero). That is a first-order force balance whose
speed comes from the orifices and the spring: filling the chamber through the 0.8 mm damping
orifice takes some 40 ms for a full stroke at 10 bar, so the pilot opens the valve slowly;
draining through the free-flow check beside it closes the valve in a few ms (in the limit
cycle of lower-fast: 5 ms median, 13 ms at most). The steady lift is the
quasi-static POCV of Hopsan and Simscape, y* = y_chk + k (p_pilot - p_L) / p_span. The oil
the piston draws from the pilot line is passed to line L by its back side, so the piston moves
oil from one line to L and stores none.

Flow through the poppet: Q = o(y) C_d pi d h_max sqrt(2 / rho) f(p_L - p_line), o the open
fraction of the curtain area (proportional to lift, rounded into [0, 1]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param

# Roundings, in fractions of full lift: the max() of poppet and piston, the end stops, the
# open fraction's corners. Small against the spring's travel, large enough for a finite slope.
LIFT_ROUNDING = 0.01
# Rounding of the min() between the pin's and the spring's force, as pressure on the seat.
CONTACT_ROUNDING_PA = 0.2e5


@dataclass(frozen=True)
class CheckValveParams(Parameters):
    seat_diameter_m: float = param(
        0.010,
        "m",
        "assumed, typical: cartridge POCV of the 60-80 L/min class (8-12 mm seat)",
        gt=1e-3,
        le=0.05,
    )
    max_lift_fraction: float = param(
        0.25,
        "-",
        "assumed, typical: full lift d/4, where the curtain area pi d h equals the seat area",
        gt=0.01,
        le=1.0,
    )
    discharge_coefficient: float = param(
        0.65, "-", "sharp-edged seat and orifices, typical 0.6-0.7", gt=0.1, le=1.0
    )
    cracking_pa: float = param(1.0e5, "Pa", "DESIGN section 4: cracking about 1 bar", ge=0.0)
    spring_span_pa: float = param(
        2.0e5,
        "Pa",
        "assumed, typical: seat pressure above cracking that compresses the spring to full "
        "lift (spring rate x full lift / seat area, 6.3 N/mm on the default poppet)",
        ge=1e3,  # softer than 0.01 bar per lift the poppet is a switch no step resolves
        le=1e8,
    )
    pilot_ratio: float = param(
        3.5, "-", "DESIGN section 4: pilot ratio about 3.5 (Hopsan POCV)", gt=0.0, le=20.0
    )
    pilot_clearance_fraction: float = param(
        0.1,
        "-",
        "assumed, typical: travel of the retracted pilot piston before it meets the poppet",
        gt=0.0,
        le=1.0,
    )
    pilot_orifice_diameter_m: float = param(
        0.8e-3,
        "m",
        "assumed, typical: pilot damping orifice 0.5-1.0 mm",
        gt=1e-5,
        le=0.01,
    )
    pilot_check_diameter_m: float = param(
        2.5e-3,
        "m",
        "assumed, typical: free-flow check beside the damping orifice (throttle-check)",
        ge=0.0,
        le=0.02,
    )
    stop_span_pa: float = param(
        20000e5,
        "Pa",
        "assumed: stiffness of the piston's end stops and of its pin on the poppet, as seat "
        "pressure per full lift of compression (100 bar moves a stop 13 um)",
        ge=1e8,  # softer, the stop is no stop
        le=2e10,  # converged at 1 ms up to here (dp range within 1 % of dt/4); 2e11 is not
    )
    laminar_pa: float = param(
        0.2e5,
        "Pa",
        "assumed: turbulent-to-laminar transition of the orifice law",
        ge=1e2,  # below, the law's slope at zero is too steep for any step (division by ~0)
        le=1e6,
    )

    @property
    def seat_area_m2(self) -> float:
        return math.pi / 4.0 * self.seat_diameter_m**2

    def flow_coefficient(self, density_kg_m3: float) -> float:
        """C_d pi d h_max sqrt(2 / rho) [m^3/(s Pa^0.5)], fully open."""
        curtain = math.pi * self.seat_diameter_m**2 * self.max_lift_fraction
        return self.discharge_coefficient * curtain * math.sqrt(2.0 / density_kg_m3)

    def pilot_coefficients(self, density_kg_m3: float) -> tuple[float, float]:
        """(damping orifice, free-flow check) orifice coefficients [m^3/(s Pa^0.5)]."""
        s = self.discharge_coefficient * math.sqrt(2.0 / density_kg_m3) * math.pi / 4.0
        return s * self.pilot_orifice_diameter_m**2, s * self.pilot_check_diameter_m**2

    @property
    def pilot_swept_volume_m3(self) -> float:
        """V_x: pilot chamber volume swept per full lift (k A_s h_max)."""
        lift = self.max_lift_fraction * self.seat_diameter_m
        return self.pilot_ratio * self.seat_area_m2 * lift


@dataclass(frozen=True)
class ReliefValveParams(Parameters):
    setting_pa: float = param(
        210e5, "Pa", "DESIGN section 4: relief A->L and B->L at 210 bar", gt=0.0
    )
    conductance_m3_s_pa: float = param(
        1.3e-9,
        "m^3/(s Pa)",
        "assumed, typical: 80 L/min at 10 bar override",
        gt=0.0,
        le=1e-6,  # 1000 x the default: a relief that large is a short circuit, not a valve
    )
    smoothing_pa: float = param(1.0e5, "Pa", "assumed: rounding of the cracking corner", gt=0.0)
    opening_tau_s: float = param(
        0.003,
        "s",
        "assumed, typical: a direct-acting poppet relief (the closed-circuit pump's HPRV) "
        "opens from crack to full flow in a few ms (2-5 ms); its opening follows the "
        "pressure first-order with this time constant (poppet mass and damping orifice)",
        gt=1e-4,
        le=0.1,
    )


def smooth_positive(x: np.ndarray, width: float) -> np.ndarray:
    """A C1 ramp max(x, 0) rounded over ``width`` (softplus form, exact far from zero)."""
    x = np.asarray(x)
    return width * np.logaddexp(0.0, x / width)


def orifice_law(dp_pa: np.ndarray, laminar_pa: float) -> np.ndarray:
    """f(dp) = sign(dp) sqrt|dp|, laminar below ``laminar_pa`` (no infinite slope at zero)."""
    dp = np.asarray(dp_pa)
    return dp / np.sqrt(np.sqrt(dp * dp + laminar_pa * laminar_pa))


def orifice_flow(dp_pa: np.ndarray, coefficient: float, laminar_pa: float) -> np.ndarray:
    """Q = k sign(dp) sqrt|dp|, regularised to laminar below ``laminar_pa``."""
    return coefficient * orifice_law(dp_pa, laminar_pa)


def check_lift(p_line_pa: np.ndarray, p_charge_pa: np.ndarray, cv: CheckValveParams) -> np.ndarray:
    """y_chk: where the poppet alone stands (negative: pressed on its seat)."""
    return (np.asarray(p_charge_pa) - p_line_pa - cv.cracking_pa) / cv.spring_span_pa


def pilot_contact_pa(piston: np.ndarray, y_chk: np.ndarray, cv: CheckValveParams) -> np.ndarray:
    """The force between pilot piston and poppet, as pressure on the seat: none before the
    piston meets the poppet (y_p < 0), the pin's stiffness while the poppet is still seated,
    the spring and seat pressures p_span (y_p - y_chk) once it is lifted (the smaller of the
    two, rounded)."""
    w = LIFT_ROUNDING
    y = np.asarray(piston)
    seat = cv.stop_span_pa * smooth_positive(y, w)
    spring = cv.spring_span_pa * smooth_positive(y - y_chk, w)
    return seat - smooth_positive(seat - spring, CONTACT_ROUNDING_PA)


def poppet_lift(piston: np.ndarray, y_chk: np.ndarray, cv: CheckValveParams) -> np.ndarray:
    """y = max(y_chk, lift by the piston), rounded; the piston lifts the poppet by its travel
    less the pin's compression."""
    by_piston = np.asarray(piston) - pilot_contact_pa(piston, y_chk, cv) / cv.stop_span_pa
    return by_piston + smooth_positive(np.asarray(y_chk) - by_piston, LIFT_ROUNDING)


def open_fraction(lift: np.ndarray) -> np.ndarray:
    """Curtain area over full area: the lift rounded into [0, 1]."""
    w = LIFT_ROUNDING
    return smooth_positive(lift, w) - smooth_positive(np.asarray(lift) - 1.0, w)


def pilot_chamber_pressure(
    piston: np.ndarray, y_chk: np.ndarray, p_charge_pa: np.ndarray, cv: CheckValveParams
) -> np.ndarray:
    """p_x that balances the poppet's push and the end stops on the piston."""
    w = LIFT_ROUNDING
    y = np.asarray(piston)
    stops = cv.stop_span_pa * (
        smooth_positive(y - 1.0, w) - smooth_positive(-cv.pilot_clearance_fraction - y, w)
    )
    return np.asarray(p_charge_pa) + (pilot_contact_pa(y, y_chk, cv) + stops) / cv.pilot_ratio


def pilot_piston_rate(
    piston: np.ndarray,
    p_line_pa: np.ndarray,
    p_pilot_pa: np.ndarray,
    p_charge_pa: np.ndarray,
    cv: CheckValveParams,
    density_kg_m3: float,
) -> np.ndarray:
    """dy_p/dt [1/s]: the pilot chamber filled through the damping orifice, drained through
    orifice and check together. The check passes only draining flow, f(min(dp, 0)): the
    flow rises with dp everywhere (a smooth blend of the two conductances would not, and
    its falling stretch is an unstable mode)."""
    y_chk = check_lift(p_line_pa, p_charge_pa, cv)
    dp = np.asarray(p_pilot_pa) - pilot_chamber_pressure(piston, y_chk, p_charge_pa, cv)
    g_orifice, g_check = cv.pilot_coefficients(density_kg_m3)
    lam = cv.laminar_pa
    flow = g_orifice * orifice_law(dp, lam) + g_check * orifice_law(np.minimum(dp, 0.0), lam)
    return flow / cv.pilot_swept_volume_m3


def check_valve_flow(
    piston: np.ndarray,
    p_charge_pa: np.ndarray,
    p_line_pa: np.ndarray,
    cv: CheckValveParams,
    density_kg_m3: float,
) -> np.ndarray:
    """Volume flow from the charge line into the line (negative: the line discharging into L)."""
    lift = poppet_lift(piston, check_lift(p_line_pa, p_charge_pa, cv), cv)
    return open_fraction(lift) * orifice_flow(
        np.asarray(p_charge_pa) - p_line_pa, cv.flow_coefficient(density_kg_m3), cv.laminar_pa
    )


def check_valve_static_opening(
    p_line_pa: np.ndarray, p_pilot_pa: np.ndarray, p_charge_pa: np.ndarray, cv: CheckValveParams
) -> tuple[np.ndarray, np.ndarray]:
    """(piston position, open fraction) where the valve settles at these pressures: the
    quasi-static POCV its pilot piston relaxes to (arrays broadcast; bisection, since the
    chamber pressure rises monotonically with the piston)."""
    y_chk = check_lift(p_line_pa, p_charge_pa, cv)
    shape = np.broadcast_shapes(np.shape(y_chk), np.shape(p_pilot_pa))
    lo = np.full(shape, -cv.pilot_clearance_fraction - 2.0)
    hi = np.full(shape, 3.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        above = p_pilot_pa - pilot_chamber_pressure(mid, y_chk, p_charge_pa, cv) > 0.0
        lo = np.where(above, mid, lo)
        hi = np.where(above, hi, mid)
    y = 0.5 * (lo + hi)
    return y, open_fraction(poppet_lift(y, y_chk, cv))


def relief_flow(p_in_pa: np.ndarray, p_out_pa: np.ndarray, rv: ReliefValveParams) -> np.ndarray:
    """Flow through a relief valve standing open as its pressure asks, once p_in - p_out
    exceeds its setting (smoothed corner): the static characteristic."""
    return rv.conductance_m3_s_pa * relief_static_opening(p_in_pa, p_out_pa, rv)


def relief_static_opening(
    p_in_pa: np.ndarray, p_out_pa: np.ndarray, rv: ReliefValveParams
) -> np.ndarray:
    """u* [Pa]: the opening a relief's pressure asks for, as the override it passes the flow
    of (its flow is G u): p_in - p_out - setting, rounded at the corner."""
    over = np.asarray(p_in_pa) - np.asarray(p_out_pa) - rv.setting_pa
    return smooth_positive(over, rv.smoothing_pa)


def relief_opening_rate(
    opening_pa: np.ndarray, p_in_pa: np.ndarray, p_out_pa: np.ndarray, rv: ReliefValveParams
) -> np.ndarray:
    """du/dt = (u* - u) / tau_r: the relief's opening follows its pressure's ask first-order
    (opening and closing alike); its flow is G u (:func:`relief_opening_flow`)."""
    return (relief_static_opening(p_in_pa, p_out_pa, rv) - opening_pa) / rv.opening_tau_s


def relief_opening_flow(opening_pa: np.ndarray, rv: ReliefValveParams) -> np.ndarray:
    """Flow through a relief open by u: G u."""
    return rv.conductance_m3_s_pa * np.asarray(opening_pa)
