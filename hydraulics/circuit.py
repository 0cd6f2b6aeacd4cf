"""The displacement-controlled circuit of the paper's Fig. 1, as pure functions.

State (last axis of every state array, so that many machines can be stepped at once):

====  ================  ===========================================================
 idx  name              meaning
====  ================  ===========================================================
  0   disp_m3           pump displacement V [m^3/rev], positive delivers B -> A
  1   p_a_pa            cap-side pressure incl. line A [Pa gauge]
  2   p_b_pa            rod-side pressure incl. line B [Pa gauge]
  3   p_charge_pa       charge line / accumulator pressure p_L [Pa gauge]
  4   pocv_a_piston     pilot piston of the check valve L -> A (piloted by B) [full lifts]
  5   pocv_b_piston     pilot piston of the check valve L -> B (piloted by A) [full lifts]
  6   relief_a_pa       opening of the relief A -> L, as the override whose flow it passes [Pa]
  7   relief_b_pa       opening of the relief B -> L [Pa]
====  ================  ===========================================================

Inputs: V_d (displacement command), x (piston position from retracted), v (piston velocity).
Nothing here knows MuJoCo; :mod:`hydraulics.actuator` couples it.

Every node is an oil balance (:mod:`hydraulics.fluid`): flows are counted as oil, volume at
atmospheric density (``q = r(p_upstream) Q``), each flow leaves one node and enters another
with the same value, and the only flows across the circuit's boundary are the charge pump's
delivery, the charge relief's discharge to tank and the pump's case drain (each line's leak
into the pump case, which drains to tank). The pump moves n V of its inlet's
mixture, so a cavitating inlet delivers only the oil it holds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from hydraulics.charge import (
    BLADDER_ROUNDING,
    ChargeParams,
    charge_capacitance,
    charge_line_oil_m3,
    charge_pump_flow,
    charge_relief_flow,
)
from hydraulics.cylinder import CylinderParams, chamber_volumes
from hydraulics.fluid import ATMOSPHERE_PA, FluidParams, density_ratio, density_ratio_slope
from hydraulics.friction import FrictionParams, friction_force
from hydraulics.parameters import Parameters, iter_parameters, param, replace_dotted
from hydraulics.pump import LIMITER_ROUNDING, PumpParams, displacement_rate
from hydraulics.step_error import StepToleranceParams
from hydraulics.valves import (
    CONTACT_ROUNDING_PA,
    LIFT_ROUNDING,
    CheckValveParams,
    ReliefValveParams,
    check_valve_flow,
    check_valve_static_opening,
    pilot_piston_rate,
    relief_opening_flow,
    relief_opening_rate,
    relief_static_opening,
)

STATE_NAMES = (
    "disp_m3",
    "p_a_pa",
    "p_b_pa",
    "p_charge_pa",
    "pocv_a_piston",
    "pocv_b_piston",
    "relief_a_pa",
    "relief_b_pa",
)
N_STATES = len(STATE_NAMES)
DISP, P_A, P_B, P_L, S_A, S_B, R_A, R_B = range(N_STATES)


@dataclass(frozen=True)
class HydraulicParams(Parameters):
    """Every parameter of the lift circuit; dotted names start with ``hydraulics.``."""

    bulk_modulus_pa: float = param(
        1.2e9,
        "Pa",
        "DESIGN section 5 (Table 1 set): the liquid's, with hose compliance; entrained air "
        "lowers it near atmosphere (hydraulics.fluid)",
        gt=1e7,
        le=3e9,
    )
    fluid: FluidParams = field(default_factory=FluidParams)
    pump: PumpParams = field(default_factory=PumpParams)
    cylinder: CylinderParams = field(default_factory=CylinderParams)
    pocv: CheckValveParams = field(default_factory=CheckValveParams)
    relief: ReliefValveParams = field(default_factory=ReliefValveParams)
    charge: ChargeParams = field(default_factory=ChargeParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    step: StepToleranceParams = field(default_factory=StepToleranceParams)

    def __post_init__(self) -> None:
        super().__post_init__()
        # One bulk modulus for the whole circuit: the fluid group carries it for its functions.
        if self.fluid.bulk_modulus_pa != self.bulk_modulus_pa:
            fluid = dataclasses.replace(self.fluid, bulk_modulus_pa=self.bulk_modulus_pa)
            object.__setattr__(self, "fluid", fluid)

    def rows(self):
        return [
            r
            for r in iter_parameters(self, "hydraulics")
            if r.name != "hydraulics.fluid.bulk_modulus_pa"
        ]

    def with_override(self, dotted_name: str, value: float) -> HydraulicParams:
        parts = dotted_name.split(".")
        if parts[0] != "hydraulics" or len(parts) < 2:
            raise KeyError(f"unknown parameter {dotted_name!r}: names start with 'hydraulics.'")
        if parts[1:] == ["fluid", "bulk_modulus_pa"]:
            parts = ["hydraulics", "bulk_modulus_pa"]
        return replace_dotted(self, parts[1:], value, dotted_name)


class Flows(NamedTuple):
    """Every flow of the circuit, as oil [m^3/s at atmospheric density]."""

    pump_b_to_a: np.ndarray
    internal_leak_a_to_b: np.ndarray  # pump cross-port and piston seals
    pocv_l_to_a: np.ndarray
    pocv_l_to_b: np.ndarray
    pilot_b_to_l: np.ndarray  # drawn from B by valve A's pilot piston, passed to L
    pilot_a_to_l: np.ndarray  # drawn from A by valve B's pilot piston, passed to L
    relief_a_to_l: np.ndarray
    relief_b_to_l: np.ndarray
    charge_pump: np.ndarray  # from tank: across the boundary
    charge_relief: np.ndarray  # to tank: across the boundary
    case_drain_a: np.ndarray  # line A to the pump case and tank: across the boundary
    case_drain_b: np.ndarray  # line B to the pump case and tank: across the boundary

    @property
    def charge_supply(self) -> np.ndarray:
        """Net flow the charge circuit brings in from tank (pump less relief)."""
        return self.charge_pump - self.charge_relief

    @property
    def boundary(self) -> np.ndarray:
        """Net flow into the circuit across its boundary: the charge supply less the case
        drain."""
        return self.charge_supply - self.case_drain_a - self.case_drain_b

    @property
    def charge_line_out(self) -> np.ndarray:
        """Net flow the charge line gives to the lines A and B."""
        return (
            self.pocv_l_to_a
            + self.pocv_l_to_b
            - self.relief_a_to_l
            - self.relief_b_to_l
            - self.pilot_a_to_l
            - self.pilot_b_to_l
        )


def _upstream(dp: np.ndarray, r_from: np.ndarray, r_to: np.ndarray) -> np.ndarray:
    return np.where(dp >= 0.0, r_from, r_to)


def flows(state: np.ndarray, p: HydraulicParams) -> Flows:
    """All valve, pump and leakage flows at ``state`` (shape (..., N_STATES))."""
    s = np.asarray(state)
    disp, p_a, p_b, p_l = s[..., DISP], s[..., P_A], s[..., P_B], s[..., P_L]
    fl, rho = p.fluid, p.fluid.density_kg_m3
    r_a, r_b, r_l = density_ratio(p_a, fl), density_ratio(p_b, fl), density_ratio(p_l, fl)
    dp = p_a - p_b
    k_leak = p.pump.cross_port_leakage_m3_s_pa + p.cylinder.internal_leakage_m3_s_pa
    q_la = check_valve_flow(s[..., S_A], p_l, p_a, p.pocv, rho)
    q_lb = check_valve_flow(s[..., S_B], p_l, p_b, p.pocv, rho)
    vx = p.pocv.pilot_swept_volume_m3
    zero = np.zeros(np.shape(p_l))
    return Flows(
        pump_b_to_a=p.pump.speed_rev_s * disp * np.where(disp >= 0.0, r_b, r_a),
        internal_leak_a_to_b=k_leak * dp * _upstream(dp, r_a, r_b),
        pocv_l_to_a=q_la * _upstream(q_la, r_l, r_a),
        pocv_l_to_b=q_lb * _upstream(q_lb, r_l, r_b),
        pilot_b_to_l=vx * pilot_piston_rate(s[..., S_A], p_a, p_b, p_l, p.pocv, rho),
        pilot_a_to_l=vx * pilot_piston_rate(s[..., S_B], p_b, p_a, p_l, p.pocv, rho),
        relief_a_to_l=r_a * relief_opening_flow(s[..., R_A], p.relief),
        relief_b_to_l=r_b * relief_opening_flow(s[..., R_B], p.relief),
        charge_pump=zero + charge_pump_flow(p.pump.speed_rev_s, p.charge),
        charge_relief=r_l * charge_relief_flow(p_l, p.charge),
        # as oil at the line's density (a line below atmosphere draws from the case)
        case_drain_a=p.pump.case_drain_m3_s_pa * p_a * r_a,
        case_drain_b=p.pump.case_drain_m3_s_pa * p_b * r_b,
    )


def derivatives(
    state: np.ndarray,
    disp_cmd_m3: np.ndarray,
    x_m: np.ndarray,
    v_mps: np.ndarray,
    p: HydraulicParams,
) -> np.ndarray:
    """d(state)/dt of the circuit; every argument broadcasts over leading (batch) axes.

    Pressure build-up is Eq. 5-6 as oil balances, with position-dependent volumes (Eq. 7-8
    generalised), the mixture density r(p) and the valve flows added:
        dp_A/dt = [q_pump - r_A A_p v - q_leak + q_LA - q_rA - q_pilot,A] / (V_A(x) r'(p_A))
        dp_B/dt = [-q_pump + r_B alpha A_p v + q_leak + q_LB - q_rB - q_pilot,B] / (V_B r'(p_B))
    which is Eq. 5-6 with K_eff = r / r' wherever r = 1. The pilot pistons follow
    :func:`hydraulics.valves.pilot_piston_rate`, the reliefs' openings
    :func:`hydraulics.valves.relief_opening_rate`.
    """
    s = np.asarray(state)
    q = flows(s, p)
    p_a, p_b, p_l = s[..., P_A], s[..., P_B], s[..., P_L]
    fl = p.fluid
    a_p = p.cylinder.piston_area_m2
    alpha = p.cylinder.area_ratio
    vol_a, vol_b = chamber_volumes(x_m, p.cylinder)

    out = np.empty(
        np.broadcast_shapes(
            s.shape,
            np.shape(x_m) + (N_STATES,),
            np.shape(v_mps) + (N_STATES,),
            np.shape(disp_cmd_m3) + (N_STATES,),
        )
    )
    out[..., DISP] = displacement_rate(s[..., DISP], disp_cmd_m3, p.pump, p_a, p_b, p_l)
    into_a = (
        q.pump_b_to_a
        - q.internal_leak_a_to_b
        + q.pocv_l_to_a
        - q.relief_a_to_l
        - q.pilot_a_to_l
        - q.case_drain_a
        - density_ratio(p_a, fl) * a_p * v_mps
    )
    into_b = (
        -q.pump_b_to_a
        + q.internal_leak_a_to_b
        + q.pocv_l_to_b
        - q.relief_b_to_l
        - q.pilot_b_to_l
        - q.case_drain_b
        + density_ratio(p_b, fl) * alpha * a_p * v_mps
    )
    out[..., P_A] = into_a / (vol_a * density_ratio_slope(p_a, fl))
    out[..., P_B] = into_b / (vol_b * density_ratio_slope(p_b, fl))
    c_l = charge_capacitance(p_l, p.charge, fl)
    out[..., P_L] = (q.charge_supply - q.charge_line_out) / c_l
    vx = p.pocv.pilot_swept_volume_m3
    out[..., S_A] = q.pilot_b_to_l / vx
    out[..., S_B] = q.pilot_a_to_l / vx
    out[..., R_A] = relief_opening_rate(s[..., R_A], p_a, p_l, p.relief)
    out[..., R_B] = relief_opening_rate(s[..., R_B], p_b, p_l, p.relief)
    return out


def stored_oil_m3(state: np.ndarray, x_m: np.ndarray, p: HydraulicParams) -> np.ndarray:
    """Oil held by the circuit [m^3 at atmospheric density]: chambers with their lines, the
    charge line and its accumulator. The pilot chambers hold a fixed amount and are left out.
    Its rate of change equals ``flows(...).boundary`` (the oil balance)."""
    s = np.asarray(state)
    vol_a, vol_b = chamber_volumes(x_m, p.cylinder)
    fl = p.fluid
    return (
        vol_a * density_ratio(s[..., P_A], fl)
        + vol_b * density_ratio(s[..., P_B], fl)
        + charge_line_oil_m3(s[..., P_L], p.charge, fl)
    )


def cylinder_force(
    state: np.ndarray,
    v_mps: np.ndarray,
    p: HydraulicParams,
    friction_n: np.ndarray | None = None,
) -> np.ndarray:
    """Net force of both cylinders on the boom, positive extending: A_p (p_A - alpha p_B) - F_f.

    The pressure part is the right-hand side of Eq. 3 without the load; friction is the
    Coulomb-Stribeck-viscous curve of :func:`hydraulics.friction.friction_force`
    (``friction_n``, when the caller has it already).
    """
    s = np.asarray(state)
    a_p = p.cylinder.piston_area_m2
    pressure_force = a_p * (s[..., P_A] - p.cylinder.area_ratio * s[..., P_B])
    if friction_n is None:
        friction_n = friction_force(v_mps, s[..., P_A], s[..., P_B], p.friction)
    return pressure_force - friction_n


def quadrant(disp_m3: np.ndarray, dp_pa: np.ndarray) -> np.ndarray:
    """Pump operating quadrant (paper Fig. 2) from the signs of the flow (V) and of p_A - p_B.

    I: V >= 0, dp >= 0 (lifting, pumping); II: V >= 0, dp < 0 (motoring);
    III: V < 0, dp < 0 (lowering against friction, pumping into B);
    IV: V < 0, dp >= 0 (lowering with load, motoring).
    """
    disp = np.asarray(disp_m3)
    dp = np.asarray(dp_pa)
    lifting = disp >= 0.0
    positive = dp >= 0.0
    return np.where(lifting, np.where(positive, 1, 2), np.where(positive, 4, 3)).astype(np.int8)


def initial_state(p: HydraulicParams, p_a_pa: Any, p_b_pa: Any = None) -> np.ndarray:
    """A state at rest: zero displacement, charge at its relief setting, the pilot pistons
    and the reliefs where they settle at these pressures. Arrays of pressures (M,) give M states (M,
    N_STATES), each the bits one of them gives alone."""
    p_a = np.asarray(p_a_pa, dtype=float)
    s = np.zeros(p_a.shape + (N_STATES,))
    s[..., P_L] = p.charge.relief_setting_pa
    s[..., P_B] = p.charge.relief_setting_pa if p_b_pa is None else p_b_pa
    s[..., P_A] = p_a
    # both valves in one bisection: line and pilot pressures swap between A and B
    line = np.stack([s[..., P_A], s[..., P_B]])
    pistons = check_valve_static_opening(line, line[::-1], s[..., P_L], p.pocv)[0]
    s[..., S_A], s[..., S_B] = pistons
    s[..., R_A] = relief_static_opening(s[..., P_A], s[..., P_L], p.relief)
    s[..., R_B] = relief_static_opening(s[..., P_B], s[..., P_L], p.relief)
    return s


def holding_pressure_a(load_force_n: float, p_b_pa: float, p: HydraulicParams) -> float:
    """p_A that holds F_L at rest: (F_L + alpha A_p p_B) / A_p (Eq. 3 with v = 0)."""
    a_p = p.cylinder.piston_area_m2
    return (load_force_n + p.cylinder.area_ratio * a_p * p_b_pa) / a_p


# A step whose pilot piston passes an end stop by more than this (a few times the stops'
# rounding LIFT_ROUNDING, in full lifts) is taken again in REFINE_SUBSTEPS steps.
STOP_OVERRUN = 2.0 * LIFT_ROUNDING
REFINE_SUBSTEPS = 10
# A step that misses its tolerance (hydraulics.step_error) is taken again in REFINE_SUBSTEPS
# sub-steps, those that still miss it in REFINE_SUBSTEPS as many: at most this many rounds.
REFINE_ROUNDS = 2
# The unknowns of the step's 7 x 7 solve (y_A, y_B, u_A, u_B, m_A, m_B, m_L): the row of the
# network's output for each.
ORDER = (3, 4, 5, 6, 0, 1, 2)

# Forward-difference steps of the oracle Jacobian (flow_jacobian_fd), per state: absolute, in
# each state's unit.
FD_STEP = (1e-12, 1.0, 1.0, 1.0, 1e-7, 1e-7, 1.0, 1.0)
# The step may take an absolute pressure at most to this fraction of itself (a guard against
# a linearised step overshooting vacuum; the mixture's density keeps real steps far from it).
VACUUM_GUARD = 0.1
# Newton steps that turn the oil a node holds back into its pressure, from the linearised
# pressure: quadratic convergence, below the tolerance after two or three in operation; the
# cap is for steps far from it (a charge line drained across its accumulator's precharge).
NEWTON_ITERATIONS = 12
NEWTON_TOLERANCE_PA = 1e-3  # a step this small ends them (the next is below rounding)


def linearly_implicit_step(
    state: np.ndarray, disp_cmd_m3: float, x_m: float, v_mps: float, dt_s: float, p: HydraulicParams
) -> np.ndarray:
    """One linearly-implicit (Rosenbrock-Euler) step of :func:`derivatives`, taken in the oil
    each node holds: Delta m = h (I - h J)^-1 g, with g the oil flows, J their Jacobian in
    closed form, and the chambers' volume change (their volumes at x -+ h v / 2: x, v are
    the piston's mid-step position and its velocity over the step) and the displacement's own
    step as known increments; the pressures are then recovered from the oil held by Newton
    steps (see :func:`step_kernel`). L-stable on the stiff valve modes. A new flow term needs
    its derivatives in ``flow_jacobian`` too (tests/test_jacobian.py holds every entry to
    differences of the flows).

    A state of shape (N_STATES,) with scalar inputs takes the plain-float fast path; anything
    with leading batch axes (inputs broadcast against them) goes through the same arithmetic on
    arrays, so a machine stepped in a batch gives the same bits as stepped alone.
    """
    s = np.asarray(state, dtype=float)
    c = step_constants(p)
    if s.shape == (N_STATES,) and all(np.ndim(a) == 0 for a in (disp_cmd_m3, x_m, v_mps)):
        return np.array(
            step_kernel(*s.tolist(), float(disp_cmd_m3), float(x_m), float(v_mps), dt_s, c)[
                :N_STATES
            ]
        )
    shape = np.broadcast_shapes(s.shape[:-1], np.shape(disp_cmd_m3), np.shape(x_m), np.shape(v_mps))
    flat = np.broadcast_to(s, shape + (N_STATES,)).reshape(-1, N_STATES)
    args = [np.broadcast_to(a, shape).reshape(-1).astype(float) for a in (disp_cmd_m3, x_m, v_mps)]
    cols = step_kernel_batch(*(flat[:, i].copy() for i in range(N_STATES)), *args, dt_s, c)
    return np.stack(cols[:N_STATES], axis=-1).reshape(shape + (N_STATES,))


def linearly_implicit_step_fd(
    state: np.ndarray, disp_cmd_m3: float, x_m: float, v_mps: float, dt_s: float, p: HydraulicParams
) -> np.ndarray:
    """The textbook reference: a linearly-implicit step in the pressures themselves,
    x+ = x + (I - h J)^-1 h f(x), from :func:`derivatives` (numpy, the components' own
    functions), J by forward differences, a dense solve. The same ODE as the fast step, by a
    different first-order scheme (it does not conserve oil exactly)."""
    s = np.asarray(state, dtype=float)
    eps = np.array(FD_STEP)
    batch = np.repeat(s[None, :], N_STATES + 1, axis=0)
    batch[1:] += np.diag(eps)
    f_all = derivatives(batch, disp_cmd_m3, x_m, v_mps, p)
    f0 = f_all[0]
    jac = ((f_all[1:] - f0) / eps[:, None]).T
    out = s + np.linalg.solve(np.eye(N_STATES) - dt_s * jac, dt_s * f0)
    vmax = p.pump.displacement_max_m3
    out[DISP] = np.clip(out[DISP], -vmax, vmax)
    floor = VACUUM_GUARD * (s[P_A : P_L + 1] + ATMOSPHERE_PA) - ATMOSPHERE_PA
    out[P_A : P_L + 1] = np.maximum(out[P_A : P_L + 1], floor)
    return out


# -- fast path ----------------------------------------------------------------------------------
#
# The step below is written once, as a factory over a handful of primitive operations, and built
# three times: with plain-float operations (one machine inside a MuJoCo callback), with numpy
# operations over 1-D arrays (many machines at once), and compiled by numba
# (hydraulics.native). All evaluate the same expressions in the same order with IEEE double
# arithmetic, and the array form calls the same ``math`` functions element by element for
# exp/log1p/tanh (numpy's SIMD versions may differ from libm in the last bit), so they give
# identical bits. The right-hand side ``rhs`` repeats :func:`derivatives` in those primitives
# (tests hold the two equal over random states); the Jacobian of its flows is written out in
# closed form (flow_jacobian), its forward difference (flow_jacobian_fd) kept as the oracle.


class StepConstants(tuple):
    """Every number the fast step needs, computed once from :class:`HydraulicParams`."""

    __slots__ = ()


# The constants, in kernel order: one name each (the kernel reads them by these indices).
CONSTANT_NAMES = (
    "vmax",
    "rate_max",
    "inv_tau_p",
    "speed_rev_s",
    "leakage_m3_s_pa",
    "piston_area_m2",
    "rod_side_area_m2",
    "stroke_m",
    "end_volume_m3",
    "inv_bulk_pa",
    "one_plus_air",
    "air_atm_pa",
    "valve_coefficient",
    "laminar2_pa2",
    "inv_span_pa",
    "cracking_pa",
    "span_pa",
    "inv_pilot_ratio",
    "clearance",
    "stop_span_pa",
    "pilot_orifice_coefficient",
    "pilot_check_coefficient",
    "inv_laminar_pa",
    "inv_pilot_volume_m3",
    "pilot_volume_m3",
    "relief_setting_pa",
    "relief_conductance_x_width",
    "inv_relief_width",
    "charge_relief_setting_pa",
    "charge_relief_conductance_x_width",
    "inv_charge_relief_width",
    "charge_pump_m3_s",
    "charge_line_volume_m3",
    "accumulator_gas_m3",
    "precharge_abs_pa",
    "coulomb_n",
    "breakaway_excess_n",
    "stribeck_velocity_mps",
    "coulomb_velocity_mps",
    "viscous_n_s_m",
    "friction_pressure_m2",
    "area_ratio",
    "case_drain_m3_s_pa",
    "limiter_setting_pa",
    "inv_limiter_band_pa",
    "limiter_width_pa",
    "relief_width_pa",
    "relief_conductance_m3_s_pa",
    "inv_relief_tau_s",
    "inv_pressure_tolerance_pa",
    "inv_lift_tolerance",
)
N_CONST = len(CONSTANT_NAMES)
_C = {name: i for i, name in enumerate(CONSTANT_NAMES)}

_CONSTANTS: dict[int, tuple[HydraulicParams, StepConstants]] = {}


def step_constants(p: HydraulicParams) -> StepConstants:
    """The constants of :func:`step_kernel` for ``p`` (cached per parameter object)."""
    hit = _CONSTANTS.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    p.friction.check()
    pump, cyl, cv, rv, ch, fl, fr = (
        p.pump,
        p.cylinder,
        p.pocv,
        p.relief,
        p.charge,
        p.fluid,
        p.friction,
    )
    a_p = cyl.piston_area_m2
    alpha = cyl.area_ratio
    g_orifice, g_check = cv.pilot_coefficients(fl.density_kg_m3)
    values = {
        "vmax": pump.displacement_max_m3,
        "rate_max": pump.swash_rate_max_per_s * pump.displacement_max_m3,
        "inv_tau_p": 1.0 / pump.tau_s,
        "speed_rev_s": pump.speed_rev_s,
        "leakage_m3_s_pa": pump.cross_port_leakage_m3_s_pa + cyl.internal_leakage_m3_s_pa,
        "piston_area_m2": a_p,
        "rod_side_area_m2": alpha * a_p,
        "stroke_m": cyl.stroke_m,
        "end_volume_m3": cyl.line_volume_m3 + cyl.dead_volume_m3,
        "inv_bulk_pa": 1.0 / fl.bulk_modulus_pa,
        "one_plus_air": 1.0 + fl.entrained_air_ratio,
        "air_atm_pa": fl.entrained_air_ratio * ATMOSPHERE_PA,
        "valve_coefficient": cv.flow_coefficient(fl.density_kg_m3),
        "laminar2_pa2": cv.laminar_pa * cv.laminar_pa,
        "inv_span_pa": 1.0 / cv.spring_span_pa,
        "cracking_pa": cv.cracking_pa,
        "span_pa": cv.spring_span_pa,
        "inv_pilot_ratio": 1.0 / cv.pilot_ratio,
        "clearance": cv.pilot_clearance_fraction,
        "stop_span_pa": cv.stop_span_pa,
        "pilot_orifice_coefficient": g_orifice,
        "pilot_check_coefficient": g_check,
        "inv_laminar_pa": 1.0 / cv.laminar_pa,
        "inv_pilot_volume_m3": 1.0 / cv.pilot_swept_volume_m3,
        "pilot_volume_m3": cv.pilot_swept_volume_m3,
        "relief_setting_pa": rv.setting_pa,
        "relief_conductance_x_width": rv.conductance_m3_s_pa * rv.smoothing_pa,
        "inv_relief_width": 1.0 / rv.smoothing_pa,
        "charge_relief_setting_pa": ch.relief_setting_pa,
        "charge_relief_conductance_x_width": ch.relief_conductance_m3_s_pa * ch.relief_smoothing_pa,
        "inv_charge_relief_width": 1.0 / ch.relief_smoothing_pa,
        "charge_pump_m3_s": pump.speed_rev_s * ch.pump_displacement_m3,
        "charge_line_volume_m3": ch.line_volume_m3,
        "accumulator_gas_m3": ch.accumulator_gas_volume_m3,
        "precharge_abs_pa": ch.accumulator_precharge_pa + ATMOSPHERE_PA,
        "coulomb_n": fr.coulomb_n,
        "breakaway_excess_n": fr.breakaway_n - fr.coulomb_n,
        "stribeck_velocity_mps": fr.stribeck_velocity_mps,
        "coulomb_velocity_mps": fr.coulomb_velocity_mps,
        "viscous_n_s_m": fr.viscous_n_s_m,
        "friction_pressure_m2": fr.pressure_coefficient_m2,
        "area_ratio": alpha,
        "case_drain_m3_s_pa": pump.case_drain_m3_s_pa,
        "limiter_setting_pa": pump.limiter_setting_pa,
        "inv_limiter_band_pa": 1.0 / pump.limiter_band_pa,
        "limiter_width_pa": LIMITER_ROUNDING * pump.limiter_band_pa,
        "relief_width_pa": rv.smoothing_pa,
        "relief_conductance_m3_s_pa": rv.conductance_m3_s_pa,
        "inv_relief_tau_s": 1.0 / rv.opening_tau_s,
        "inv_pressure_tolerance_pa": 1.0 / p.step.pressure_tolerance_pa,
        "inv_lift_tolerance": 1.0 / p.step.lift_tolerance,
    }
    c = StepConstants(float(values[name]) for name in CONSTANT_NAMES)
    if len(_CONSTANTS) > 256:
        _CONSTANTS.clear()
    _CONSTANTS[id(p)] = (p, c)
    return c


# Kernel indices into the constants (module constants: numba folds them in).
(
    _VMAX,
    _RATE_MAX,
    _INV_TAU,
    _N,
    _KLEAK,
    _AP,
    _AB,
    _STROKE,
    _BASE,
    _INV_K,
    _ONE_AIR,
    _AIR_ATM,
    _KV,
    _LAM2,
    _INV_SPAN,
    _CRACK,
    _SPAN,
    _INV_PILOT,
    _GAP,
    _STOP,
    _G_ORIFICE,
    _G_CHECK,
    _INV_LAM,
    _INV_VX,
    _VX,
    _R_SET,
    _R_CW,
    _R_INV_W,
    _C_SET,
    _C_CW,
    _C_INV_W,
    _Q_CHARGE,
    _V_LINE,
    _V_GAS,
    _P0_ABS,
    _F_C,
    _F_BRK,
    _V_ST,
    _V_C,
    _C_V,
    _F_P,
    _ALPHA,
    _KCASE,
    _PL_SET,
    _PL_INV_BAND,
    _PL_W,
    _R_W,
    _R_G,
    _R_INV_TAU,
    _INV_TOL_P,
    _INV_TOL_Y,
) = range(N_CONST)
assert _C["area_ratio"] == _ALPHA


def _make_kernels(
    exp,
    sqrt,
    tanh,
    softplus,
    logistic,
    softplus_slope,
    clip,
    maximum,
    where,
    absolute,
    every,
    matrix,
    jit=lambda f: f,
    forward_differences=False,
):
    """Build (step, force, rhs, single_step, (flow_jacobian, flow_jacobian_fd)) from
    primitive operations; see the comment above (single_step: the step without its
    sub-steps, the tests' window on the estimate).

    ``softplus(t)`` is log(1 + e^t), ``logistic(t)`` 1 / (1 + e^-t), ``softplus_slope(t)``
    the two from one exponential (the softplus the same bits as ``softplus``), ``every(b)``
    whether all of ``b`` hold (an early exit: masked so that many machines give each one's
    bits), ``matrix(n, m)`` an n x m table indexed ``a[i][j]``; ``jit`` compiles the inner
    functions (numba's form). The step linearises the flows by their closed-form Jacobian,
    or with ``forward_differences`` by the forward-difference one (the test oracle, and the
    benchmark's earlier step).
    """
    w = LIFT_ROUNDING
    inv_w = 1.0 / LIFT_ROUNDING
    wc = CONTACT_ROUNDING_PA
    inv_wc = 1.0 / CONTACT_ROUNDING_PA
    inv_wb = 1.0 / BLADDER_ROUNDING
    p_atm = ATMOSPHERE_PA
    e0, e1, e2, e3, e4, e5, e6, e7 = FD_STEP

    @jit
    def limiter(over_charge, c):
        """lambda: one line's pressure limiter's share of the servo (pump.limiter_share)."""
        wl = c[_PL_W]
        inv_wl = 1.0 / wl
        over = over_charge - c[_PL_SET]
        band = 1.0 / c[_PL_INV_BAND]
        return wl * (softplus(over * inv_wl) - softplus((over - band) * inv_wl)) * c[_PL_INV_BAND]

    @jit
    def density(p, c):
        """r(p) and dr/dp of the mixture (hydraulics.fluid)."""
        inv_k = c[_INV_K]
        e = exp(-p * inv_k)
        p_abs = p + p_atm
        gas = c[_AIR_ATM] / p_abs
        vol = e + gas
        r = c[_ONE_AIR] / vol
        return r, r * (e * inv_k + gas / p_abs) / vol

    @jit
    def valve_body(p, y, pl, r_line, r_l, c):
        """The POCV from L into the line at p, its piston at y (hydraulics.valves): the oil
        into the line, and the pilot chamber pressure that balances the piston."""
        y_chk = (pl - p - c[_CRACK]) * c[_INV_SPAN]
        seat = c[_STOP] * (w * softplus(y * inv_w))
        spring = c[_SPAN] * (w * softplus((y - y_chk) * inv_w))
        contact = seat - wc * softplus((seat - spring) * inv_wc)
        by_piston = y - contact / c[_STOP]
        lift = by_piston + w * softplus((y_chk - by_piston) * inv_w)
        opening = w * (softplus(lift * inv_w) - softplus((lift - 1.0) * inv_w))
        d = pl - p
        flow = opening * c[_KV] * d / sqrt(sqrt(d * d + c[_LAM2]))
        stops = c[_STOP] * (w * softplus((y - 1.0) * inv_w) - w * softplus((-c[_GAP] - y) * inv_w))
        return flow * where(d >= 0.0, r_l, r_line), pl + (contact + stops) * c[_INV_PILOT]

    @jit
    def valve_pilot(body, q, c):
        """The valve with its body and pilot pressure q: (oil into the line, the piston's
        rate, the oil the piston moves to L)."""
        flow, balance = body
        dpx = q - balance
        drain = -maximum(-dpx, 0.0)  # the free-flow check passes draining flow only
        rate = (
            c[_G_ORIFICE] * (dpx / sqrt(sqrt(dpx * dpx + c[_LAM2])))
            + c[_G_CHECK] * (drain / sqrt(sqrt(drain * drain + c[_LAM2])))
        ) * c[_INV_VX]
        return flow, rate, c[_VX] * rate

    @jit
    def valve(p, q, y, pl, r_line, r_l, c):
        """The POCV from L into the line at p, piloted by q, its piston at y
        (hydraulics.valves): oil into the line, the piston's rate, the oil it moves to L."""
        return valve_pilot(valve_body(p, y, pl, r_line, r_l, c), q, c)

    @jit
    def network(V, pa, pb, pl, ua, ub, ra, rb, rl, valve_a, valve_b, c):
        """Net oil into A, B and L by the pump, leakage, valves and reliefs (the chambers' own
        volume changes apart), the pistons' and the reliefs' rates: the network of
        :func:`flows`, given the densities and the two valves' outputs."""
        q_la, rate_a, pilot_b = valve_a
        q_lb, rate_b, pilot_a = valve_b
        dp = pa - pb
        q_pump = c[_N] * V * where(V >= 0.0, rb, ra)
        q_leak = c[_KLEAK] * dp * where(dp >= 0.0, ra, rb)
        # the reliefs pass G u, their openings u following u* (valves.relief_opening_rate)
        rel_a = ra * (c[_R_G] * ua)
        rel_b = rb * (c[_R_G] * ub)
        w_r = c[_R_W]
        ask_a = w_r * softplus((pa - pl - c[_R_SET]) * c[_R_INV_W])
        ask_b = w_r * softplus((pb - pl - c[_R_SET]) * c[_R_INV_W])
        rel_c = rl * (c[_C_CW] * softplus((pl - c[_C_SET]) * c[_C_INV_W]))
        case_a = c[_KCASE] * pa * ra
        case_b = c[_KCASE] * pb * rb
        out_l = q_la + q_lb - rel_a - rel_b - pilot_a - pilot_b
        return (
            q_pump - q_leak + q_la - rel_a - pilot_a - case_a,
            -q_pump + q_leak + q_lb - rel_b - pilot_b - case_b,
            c[_Q_CHARGE] - rel_c - out_l,
            rate_a,
            rate_b,
            (ask_a - ua) * c[_R_INV_TAU],
            (ask_b - ub) * c[_R_INV_TAU],
        )

    @jit
    def network_at(V, pa, pb, pl, ya, yb, ua, ub, ra, rb, rl, c):
        """:func:`network` with both valves evaluated, given the densities."""
        return network(
            V,
            pa,
            pb,
            pl,
            ua,
            ub,
            ra,
            rb,
            rl,
            valve(pa, pb, ya, pl, ra, rl, c),
            valve(pb, pa, yb, pl, rb, rl, c),
            c,
        )

    @jit
    def oil_flows(V, pa, pb, pl, ya, yb, ua, ub, c):
        """:func:`network` at a state (the valves and densities evaluated here)."""
        ra, _ = density(pa, c)
        rb, _ = density(pb, c)
        rl, _ = density(pl, c)
        return network_at(V, pa, pb, pl, ya, yb, ua, ub, ra, rb, rl, c)

    @jit
    def volumes(x, c):
        xc = clip(x, 0.0, c[_STROKE])
        return c[_BASE] + c[_AP] * xc, c[_BASE] + c[_AB] * (c[_STROKE] - xc)

    @jit
    def charge_oil(pl, c):
        """Oil held by line L with its accumulator, and its slope (charge_line_oil_m3)."""
        rl, drl = density(pl, c)
        p_abs = pl + p_atm
        p0 = c[_P0_ABS]
        u = (1.0 - p0 / p_abs) * inv_wb
        held = c[_V_LINE] * rl + c[_V_GAS] * (BLADDER_ROUNDING * softplus(u))
        return held, c[_V_LINE] * drl + c[_V_GAS] * logistic(u) * p0 / (p_abs * p_abs)

    @jit
    def rhs(V, pa, pb, pl, ya, yb, ua, ub, x, v, c):
        """d(p_A, p_B, p_L, y_A, y_B, u_A, u_B)/dt: :func:`derivatives` without the
        displacement row."""
        g_a, g_b, g_l, rate_a, rate_b, rate_ra, rate_rb = oil_flows(
            V, pa, pb, pl, ya, yb, ua, ub, c
        )
        ra, dra = density(pa, c)
        rb, drb = density(pb, c)
        _, dml = charge_oil(pl, c)
        vol_a, vol_b = volumes(x, c)
        return (
            (g_a - ra * c[_AP] * v) / (vol_a * dra),
            (g_b + rb * c[_AB] * v) / (vol_b * drb),
            g_l / dml,
            rate_a,
            rate_b,
            rate_ra,
            rate_rb,
        )

    @jit
    def chamber_pressure(held, vol, p, floor, drain_h, c):
        """The pressure at which ``vol`` holds ``held`` oil less the case drain over the step
        taken at that pressure, h k_case p r(p) (``drain_h`` = h k_case), so that the step's
        boundary flow is the flow at its end state, as an oil account reads it (Newton from
        p). Solved in the specific volume exp(-p/K) + alpha_g p_atm / p_abs, which must equal
        (1 + alpha_g) (vol + drain_h p) / held: convex less linear, falling in p: from below
        the root Newton's steps rise to it monotonically; a step from above that would pass
        the lowest pressure known to lie below the root goes halfway to it."""
        inv_k, air = c[_INV_K], c[_AIR_ATM]
        target0 = c[_ONE_AIR] * vol / held
        target1 = c[_ONE_AIR] * drain_h / held
        lo = floor
        done = p != p  # False (an array of them for many machines)
        for _ in range(NEWTON_ITERATIONS):
            e = exp(-p * inv_k)
            p_abs = p + p_atm
            gas = air / p_abs
            residual = e + gas - target0 - target1 * p  # > 0: p lies below the root
            lo = where(residual > 0.0, maximum(lo, p), lo)
            new = p + residual / (e * inv_k + gas / p_abs + target1)
            new = where(new <= lo, 0.5 * (p + lo), new)
            d = new - p
            p = where(done, p, new)
            done = done | (absolute(d) <= NEWTON_TOLERANCE_PA)
            if every(done):
                break
        return p

    @jit
    def charge_relief(pl, c):
        rl, _ = density(pl, c)
        return rl * (c[_C_CW] * softplus((pl - c[_C_SET]) * c[_C_INV_W]))

    @jit
    def charge_pressure(held, relief_lin, h_slope, h, p, floor, c):
        """The pressure at which line L holds ``held`` oil, the charge relief's discharge over
        the step taken at that pressure instead of linearised (so the step's boundary flow is
        the flow at its end state, as an oil account reads it). The residual rises with p; a
        Newton step that would pass the lowest pressure known to lie below the root goes
        halfway to it (the air's compliance near atmosphere makes plain Newton overshoot)."""
        lo = floor
        done = p != p
        for _ in range(NEWTON_ITERATIONS):
            m, dm = charge_oil(p, c)
            residual = m - held + h * (charge_relief(p, c) - relief_lin)  # < 0: p too low
            lo = where(residual < 0.0, maximum(lo, p), lo)
            new = p - residual / (dm + h_slope)
            new = where(new <= lo, 0.5 * (p + lo), new)
            d = new - p
            p = where(done, p, new)
            done = done | (absolute(d) <= NEWTON_TOLERANCE_PA)
            if every(done):
                break
        return p

    @jit
    def step_error(a, end, h, scale, c):
        """The step's error against backward Euler (hydraulics.step_error), as a fraction of
        its tolerance: the residual h g(end) - Delta of the step's equations at the state it
        reached, through the factors of (I - h J) that ``a`` holds (multipliers below the
        diagonal, U above, the step's Delta in the last column)."""
        V1, pa1, pb1, pl1, ya1, yb1, ua1, ub1 = end
        ra1, _ = density(pa1, c)
        rb1, _ = density(pb1, c)
        rl1, _ = density(pl1, c)
        g1 = network_at(V1, pa1, pb1, pl1, ya1, yb1, ua1, ub1, ra1, rb1, rl1, c)
        n_ = 7
        r = matrix(1, n_)[0]
        for i in range(n_):
            r[i] = h * g1[ORDER[i]] - a[i][n_]
        for i in range(n_):
            for r_ in range(i + 1, n_):
                r[r_] = r[r_] - a[r_][i] * r[i]
        for i in range(n_ - 1, -1, -1):
            acc = r[i]
            for j in range(i + 1, n_):
                acc = acc - a[i][j] * r[j]
            r[i] = acc / a[i][i]
        da, db, dl = scale
        lift = maximum(absolute(r[0]), absolute(r[1])) * c[_INV_TOL_Y]
        relief = maximum(absolute(r[2]), absolute(r[3]))
        chambers = maximum(absolute(da * r[4]), absolute(db * r[5]))
        pressure = maximum(maximum(relief, chambers), absolute(dl * r[6])) * c[_INV_TOL_P]
        return maximum(lift, pressure)

    @jit
    def valve_body_slope(p, y, pl, r_line, dr_line, r_l, dr_l, c):
        """:func:`valve_body` (the same values, bit for bit) with its partial derivatives in
        p, y and pl, given the densities' slopes: ((flow, d/dp, d/dy, d/dpl), (balance, d/dp,
        d/dy, d/dpl)). Each rounding gives its value and its slope from one exponential."""
        stop_k, inv_span, inv_pilot = c[_STOP], c[_INV_SPAN], c[_INV_PILOT]
        y_chk = (pl - p - c[_CRACK]) * inv_span
        sp, s_seat = softplus_slope(y * inv_w)
        seat = stop_k * (w * sp)
        sp, s_spring = softplus_slope((y - y_chk) * inv_w)
        spring = c[_SPAN] * (w * sp)
        sp, s_contact = softplus_slope((seat - spring) * inv_wc)
        contact = seat - wc * sp
        by_piston = y - contact / stop_k
        sp, s_lift = softplus_slope((y_chk - by_piston) * inv_w)
        lift = by_piston + w * sp
        sp_open, s_open = softplus_slope(lift * inv_w)
        sp_shut, s_shut = softplus_slope((lift - 1.0) * inv_w)
        opening = w * (sp_open - sp_shut)
        d = pl - p
        d2 = d * d + c[_LAM2]
        root = sqrt(sqrt(d2))
        flow = opening * c[_KV] * d / root
        sp_top, s_top = softplus_slope((y - 1.0) * inv_w)
        sp_bottom, s_bottom = softplus_slope((-c[_GAP] - y) * inv_w)
        stops = stop_k * (w * sp_top - w * sp_bottom)
        balance = pl + (contact + stops) * inv_pilot
        # The chain rule in y and in y_chk (whose slopes in p and pl are -1/span and 1/span).
        seat_y = stop_k * s_seat
        spring_y = c[_SPAN] * s_spring  # the spring's slope in y_chk is -spring_y
        contact_y = seat_y - s_contact * (seat_y - spring_y)
        contact_k = -s_contact * spring_y
        lift_y = (1.0 - contact_y / stop_k) * (1.0 - s_lift)
        lift_k = (-contact_k / stop_k) * (1.0 - s_lift) + s_lift
        open_slope = s_open - s_shut
        orifice = c[_KV] * d / root
        orifice_d = c[_KV] / root * (1.0 - 0.5 * d * d / d2)  # d/dd of K d (d^2 + p_lam^2)^-1/4
        up = d >= 0.0
        r_up = where(up, r_l, r_line)
        flow_k = open_slope * lift_k * orifice
        flow_p = (-inv_span * flow_k - opening * orifice_d) * r_up + where(up, 0.0, flow * dr_line)
        flow_l = (inv_span * flow_k + opening * orifice_d) * r_up + where(up, flow * dr_l, 0.0)
        balance_y = (contact_y + stop_k * (s_top + s_bottom)) * inv_pilot
        balance_k = contact_k * inv_pilot
        return (
            (flow * r_up, flow_p, open_slope * lift_y * orifice * r_up, flow_l),
            (balance, -inv_span * balance_k, balance_y, 1.0 + inv_span * balance_k),
        )

    @jit
    def valve_pilot_slope(body, q, c):
        """:func:`valve_pilot` on :func:`valve_body_slope`'s output, with the slopes: the
        valve's (flow, d/dp, d/dy, d/dpl) and its piston's (rate, d/dp, d/dy, d/dpl, d/dq)."""
        flow, balance = body
        b, b_p, b_y, b_l = balance
        dpx = q - b
        drain = -maximum(-dpx, 0.0)  # the free-flow check passes draining flow only
        d2o = dpx * dpx + c[_LAM2]
        d2c = drain * drain + c[_LAM2]
        ro = sqrt(sqrt(d2o))
        rc = sqrt(sqrt(d2c))
        rate = (c[_G_ORIFICE] * (dpx / ro) + c[_G_CHECK] * (drain / rc)) * c[_INV_VX]
        slope = (
            c[_G_ORIFICE] * ((1.0 - 0.5 * dpx * dpx / d2o) / ro)
            + where(dpx < 0.0, c[_G_CHECK] * ((1.0 - 0.5 * drain * drain / d2c) / rc), 0.0)
        ) * c[_INV_VX]
        return flow, (rate, -slope * b_p, -slope * b_y, -slope * b_l, slope)

    @jit
    def flow_jacobian(V, pa, pb, pl, ya, yb, ua, ub, ra, dra, rb, drb, rl, drl, c):
        """The oil flows the step linearises, at a state given its densities and their slopes:
        g, :func:`network`'s seven rows; their Jacobian in closed form, seven rows of eight
        (d/dV, d/dp_A, d/dp_B, d/dp_L, d/dy_A, d/dy_B, d/du_A, d/du_B); and the slopes of the
        case drains of A and B and of the charge relief's discharge in their pressures."""
        fa, ka = valve_pilot_slope(valve_body_slope(pa, ya, pl, ra, dra, rl, drl, c), pb, c)
        fb, kb = valve_pilot_slope(valve_body_slope(pb, yb, pl, rb, drb, rl, drl, c), pa, c)
        qa, qa_a, qa_y, qa_l = fa  # valve A's oil into A; its piston's rate (piloted by B):
        sa, sa_a, sa_y, sa_l, sa_b = ka
        qb, qb_b, qb_y, qb_l = fb
        sb, sb_b, sb_y, sb_l, sb_a = kb
        vx = c[_VX]
        g = network(V, pa, pb, pl, ua, ub, ra, rb, rl, (qa, sa, vx * sa), (qb, sb, vx * sb), c)
        n, k_leak, g_r, inv_tau = c[_N], c[_KLEAK], c[_R_G], c[_R_INV_TAU]
        fwd = V >= 0.0
        pump_v = n * where(fwd, rb, ra)
        pump_a = where(fwd, 0.0, n * V * dra)
        pump_b = where(fwd, n * V * drb, 0.0)
        dp = pa - pb
        pos = dp >= 0.0
        r_leak = where(pos, ra, rb)
        leak_a = k_leak * r_leak + where(pos, k_leak * dp * dra, 0.0)
        leak_b = -k_leak * r_leak + where(pos, 0.0, k_leak * dp * drb)
        rel_a = dra * (g_r * ua)  # the reliefs' flows r G u, in p and in u
        rel_b = drb * (g_r * ub)
        rel_ua = ra * g_r
        rel_ub = rb * g_r
        ask = c[_R_W] * c[_R_INV_W] * inv_tau
        ask_a = ask * logistic((pa - pl - c[_R_SET]) * c[_R_INV_W])
        ask_b = ask * logistic((pb - pl - c[_R_SET]) * c[_R_INV_W])
        sp, s_c = softplus_slope((pl - c[_C_SET]) * c[_C_INV_W])
        relief_l = drl * (c[_C_CW] * sp) + rl * (c[_C_CW] * c[_C_INV_W] * s_c)
        case_a = c[_KCASE] * (ra + pa * dra)
        case_b = c[_KCASE] * (rb + pb * drb)
        # line L gives valve flows and takes the reliefs' and the pilots' oil: out_l's slopes
        out_a = qa_a - rel_a - vx * sb_a - vx * sa_a
        out_b = qb_b - rel_b - vx * sb_b - vx * sa_b
        out_ya = qa_y - vx * sa_y
        out_yb = qb_y - vx * sb_y
        jac = (
            (
                pump_v,
                pump_a - leak_a + qa_a - rel_a - vx * sb_a - case_a,
                pump_b - leak_b - vx * sb_b,
                qa_l - vx * sb_l,
                qa_y,
                -vx * sb_y,
                -rel_ua,
                0.0,
            ),
            (
                -pump_v,
                -pump_a + leak_a - vx * sa_a,
                -pump_b + leak_b + qb_b - rel_b - vx * sa_b - case_b,
                qb_l - vx * sa_l,
                -vx * sa_y,
                qb_y,
                0.0,
                -rel_ub,
            ),
            (
                0.0,
                -out_a,
                -out_b,
                -relief_l - (qa_l + qb_l - vx * sa_l - vx * sb_l),
                -out_ya,
                -out_yb,
                rel_ua,
                rel_ub,
            ),
            (0.0, sa_a, sa_b, sa_l, sa_y, 0.0, 0.0, 0.0),
            (0.0, sb_a, sb_b, sb_l, 0.0, sb_y, 0.0, 0.0),
            (0.0, ask_a, 0.0, -ask_a, 0.0, 0.0, -inv_tau, 0.0),
            (0.0, 0.0, ask_b, -ask_b, 0.0, 0.0, 0.0, -inv_tau),
        )
        return g, jac, case_a, case_b, relief_l

    @jit
    def fd_row(g, gv, cols, k):
        """Row k of the forward-difference Jacobian from the perturbed columns (y_A, y_B,
        u_A, u_B, p_A, p_B, p_L) and the displacement's, in state order."""
        gk = g[k]
        return (
            (gv[k] - gk) / e0,
            (cols[4][k] - gk) / e1,
            (cols[5][k] - gk) / e2,
            (cols[6][k] - gk) / e3,
            (cols[0][k] - gk) / e4,
            (cols[1][k] - gk) / e5,
            (cols[2][k] - gk) / e6,
            (cols[3][k] - gk) / e7,
        )

    @jit
    def flow_jacobian_fd(V, pa, pb, pl, ya, yb, ua, ub, ra, dra, rb, drb, rl, drl, c):
        """:func:`flow_jacobian` by forward differences (steps FD_STEP): each column
        re-evaluates only what its state touches (a valve's body does not see its pilot
        pressure: the other side's column reuses it)."""
        body_a = valve_body(pa, ya, pl, ra, rl, c)
        body_b = valve_body(pb, yb, pl, rb, rl, c)
        val_a = valve_pilot(body_a, pb, c)
        val_b = valve_pilot(body_b, pa, c)
        g = network(V, pa, pb, pl, ua, ub, ra, rb, rl, val_a, val_b, c)
        gv = network(V + e0, pa, pb, pl, ua, ub, ra, rb, rl, val_a, val_b, c)
        pa_, pb_, pl_ = pa + e1, pb + e2, pl + e3
        ra_, _ = density(pa_, c)
        rb_, _ = density(pb_, c)
        rl_, _ = density(pl_, c)
        cols = (
            network(
                V, pa, pb, pl, ua, ub, ra, rb, rl, valve(pa, pb, ya + e4, pl, ra, rl, c), val_b, c
            ),
            network(
                V, pa, pb, pl, ua, ub, ra, rb, rl, val_a, valve(pb, pa, yb + e5, pl, rb, rl, c), c
            ),
            network(V, pa, pb, pl, ua + e6, ub, ra, rb, rl, val_a, val_b, c),
            network(V, pa, pb, pl, ua, ub + e7, ra, rb, rl, val_a, val_b, c),
            network(
                V,
                pa_,
                pb,
                pl,
                ua,
                ub,
                ra_,
                rb,
                rl,
                valve(pa_, pb, ya, pl, ra_, rl, c),
                valve_pilot(body_b, pa_, c),
                c,
            ),
            network(
                V,
                pa,
                pb_,
                pl,
                ua,
                ub,
                ra,
                rb_,
                rl,
                valve_pilot(body_a, pb_, c),
                valve(pb_, pa, yb, pl, rb_, rl, c),
                c,
            ),
            network_at(V, pa, pb, pl_, ya, yb, ua, ub, ra, rb, rl_, c),
        )
        jac = (
            fd_row(g, gv, cols, 0),
            fd_row(g, gv, cols, 1),
            fd_row(g, gv, cols, 2),
            fd_row(g, gv, cols, 3),
            fd_row(g, gv, cols, 4),
            fd_row(g, gv, cols, 5),
            fd_row(g, gv, cols, 6),
        )
        k_case = c[_KCASE]
        case_a = (k_case * pa_ * ra_ - k_case * pa * ra) / e1
        case_b = (k_case * pb_ * rb_ - k_case * pb * rb) / e2
        relief_l = (charge_relief(pl_, c) - charge_relief(pl, c)) / e3
        return g, jac, case_a, case_b, relief_l

    jacobian = flow_jacobian_fd if forward_differences else flow_jacobian

    @jit
    def single_step(V, pa, pb, pl, ya, yb, ua, ub, cmd, x, v, h, c):
        vmax, rate_max, inv_tau_p = c[_VMAX], c[_RATE_MAX], c[_INV_TAU]
        # Pump displacement (displacement_rate): d0 straight from its decoupled row.
        r = (clip(cmd, -vmax, vmax) - V) * inv_tau_p
        d0 = clip(r, -rate_max, rate_max) * where(
            (r > -rate_max) & (r < rate_max), h / (1.0 + h * inv_tau_p), h
        )
        # The pressure limiters (pump.limiter_share) take their share of the servo's flow at
        # the step's start pressures: the swash plate is the limiter's integrator.
        lam_a = limiter(pa - pl, c)
        lam_b = limiter(pb - pl, c)
        lam = where(lam_a + lam_b < 1.0, lam_a + lam_b, 1.0)
        d0 = (1.0 - lam) * d0 + (lam_b - lam_a) * (rate_max * h)
        # The step is taken in the oil each node holds (Delta m), so that what the nodes gain
        # is exactly what the flows bring: Delta m = h g(end of step), g linearised by its
        # Jacobian (flow_jacobian, in closed form), the chambers' volume change and d0 as
        # known increments.
        ra, dra = density(pa, c)
        rb, drb = density(pb, c)
        rl, drl = density(pl, c)
        ml, dml = charge_oil(pl, c)
        g, jac, case_slope_a, case_slope_b, relief_slope = jacobian(
            V, pa, pb, pl, ya, yb, ua, ub, ra, dra, rb, drb, rl, drl, c
        )
        vol_a, vol_b = volumes(x, c)
        va0, vb0 = volumes(x - 0.5 * h * v, c)
        va1, vb1 = volumes(x + 0.5 * h * v, c)
        da = 1.0 / (vol_a * dra)  # pressure per unit of oil
        db = 1.0 / (vol_b * drb)
        dl = 1.0 / dml
        hpv_a = -(va1 - va0) * ra * da  # the pressure change the volume change alone makes
        hpv_b = -(vb1 - vb0) * rb * db
        # Unknowns y_A, y_B, u_A, u_B, m_A, m_B, m_L, the stiff pistons and the reliefs'
        # openings eliminated first, without pivoting: every branch's flow rises with its
        # pressure difference (the pilot's check law is written so), which keeps the diagonal
        # of I - hJ positive.
        scale = (1.0, 1.0, 1.0, 1.0, da, db, dl)
        order = ORDER
        var = (S_A, S_B, R_A, R_B, P_A, P_B, P_L)  # the state each unknown changes
        n_ = 7
        a = matrix(n_, n_ + 1)
        for i in range(n_):
            k = order[i]
            gk = g[k]
            row = jac[k]
            known = row[DISP] * d0
            known = known + row[P_A] * hpv_a + row[P_B] * hpv_b
            for j in range(n_):
                a[i][j] = -h * row[var[j]] * scale[j]
            a[i][i] = a[i][i] + 1.0
            a[i][n_] = h * (gk + known)
        for i in range(n_):
            for r_ in range(i + 1, n_):
                m = a[r_][i] / a[i][i]
                a[r_][i] = m  # kept: step_error solves with the same factors
                for j in range(i + 1, n_ + 1):
                    a[r_][j] = a[r_][j] - m * a[i][j]
        for i in range(n_ - 1, -1, -1):
            acc = a[i][n_]
            for j in range(i + 1, n_):
                acc = acc - a[i][j] * a[j][n_]
            a[i][n_] = acc / a[i][i]
        d_ya, d_yb, d_ua, d_ub = a[0][n_], a[1][n_], a[2][n_], a[3][n_]
        d_ma, d_mb, d_ml = a[4][n_], a[5][n_], a[6][n_]
        guard = VACUUM_GUARD
        fa = guard * (pa + p_atm) - p_atm
        fb = guard * (pb + p_atm) - p_atm
        fl = guard * (pl + p_atm) - p_atm
        # the case drain as the linear step applied it (its value and slope at the start, at
        # the linearised end pressure), replaced in the Newton steps by its end-state value
        k_case = c[_KCASE]
        pa_lin = pa + da * d_ma + hpv_a
        pb_lin = pb + db * d_mb + hpv_b
        case_a = k_case * pa * ra
        case_b = k_case * pb * rb
        lin_a = case_a + case_slope_a * (pa_lin - pa)
        lin_b = case_b + case_slope_b * (pb_lin - pb)
        held_a = va0 * ra + d_ma + h * lin_a
        held_b = vb0 * rb + d_mb + h * lin_b
        pa1 = chamber_pressure(held_a, va1, maximum(pa_lin, fa), fa, h * k_case, c)
        pb1 = chamber_pressure(held_b, vb1, maximum(pb_lin, fb), fb, h * k_case, c)
        relief_0 = charge_relief(pl, c)
        relief_lin = relief_0 + relief_slope * (dl * d_ml)
        pl1 = charge_pressure(
            ml + d_ml, relief_lin, h * relief_slope, h, maximum(pl + dl * d_ml, fl), fl, c
        )
        end = (
            clip(V + d0, -vmax, vmax),
            maximum(pa1, fa),
            maximum(pb1, fb),
            maximum(pl1, fl),
            ya + d_ya,
            yb + d_yb,
            ua + d_ua,
            ub + d_ub,
        )
        err = step_error(a, end, h, (da, db, dl), c)
        return end + (err,)

    @jit
    def boundary(pa, pb, pl, c):
        """The oil each node drains across the circuit's boundary: A and B their case drain,
        L its charge relief."""
        ra, _ = density(pa, c)
        rb, _ = density(pb, c)
        return c[_KCASE] * pa * ra, c[_KCASE] * pb * rb, charge_relief(pl, c)

    @jit
    def crosses(y0, y1, c):
        """Whether a pilot piston's step passed one of its end stops (from inside the stroke to
        beyond it by more than the stops' rounding)."""
        top = (y0 < 1.0) & (y1 > 1.0 + STOP_OVERRUN)
        bottom = (y0 > -c[_GAP]) & (y1 < -c[_GAP] - STOP_OVERRUN)
        return top | bottom

    @jit
    def refined(V, pa, pb, pl, ya, yb, ua, ub, cmd, x, v, h, n, c):
        """The step taken as n sub-steps (the piston's position over them, x and v for the
        volumes, as the whole step had them); the largest sub-step error last."""
        k = h / n
        sV, sa, sb, sl, sya, syb, sua, sub = V, pa, pb, pl, ya, yb, ua, ub
        b_a = b_b = b_l = worst = 0.0 * pa
        for i in range(n):
            xi = x + ((i + 0.5) * k - 0.5 * h) * v
            sV, sa, sb, sl, sya, syb, sua, sub, err = single_step(
                sV, sa, sb, sl, sya, syb, sua, sub, cmd, xi, v, k, c
            )
            worst = maximum(worst, err)
            q_a, q_b, q_l = boundary(sa, sb, sl, c)
            b_a, b_b, b_l = b_a + k * q_a, b_b + k * q_b, b_l + k * q_l
        # The substeps drained their case drain and charge relief at each one's end state; an
        # unrefined step drains h times the flow at its end state, and so does the oil account
        # of a run: give that back and take it again at the end state (a few 1e-8 m^3).
        va1, vb1 = volumes(x + 0.5 * h * v, c)
        guard = VACUUM_GUARD
        fa = guard * (sa + p_atm) - p_atm
        fb = guard * (sb + p_atm) - p_atm
        fl = guard * (sl + p_atm) - p_atm
        ra1, _ = density(sa, c)
        rb1, _ = density(sb, c)
        ml1, _ = charge_oil(sl, c)
        drain_h = h * c[_KCASE]
        sa = chamber_pressure(va1 * ra1 + b_a, va1, sa, fa, drain_h, c)
        sb = chamber_pressure(vb1 * rb1 + b_b, vb1, sb, fb, drain_h, c)
        sl = charge_pressure(ml1 + b_l, 0.0, 0.0, h, sl, fl, c)
        return sV, sa, sb, sl, sya, syb, sua, sub, worst

    def step(V, pa, pb, pl, ya, yb, ua, ub, cmd, x, v, h, c):
        """One step: the eight next states and the step's error as a fraction of its
        tolerance (above 1: not met, even in the finest sub-steps)."""
        out = single_step(V, pa, pb, pl, ya, yb, ua, ub, cmd, x, v, h, c)
        # A piston that ran into a stop within the step (the linearisation ahead of the stop
        # saw none of its stiffness), or a step that missed its tolerance: sub-steps.
        need = crosses(ya, out[4], c) | crosses(yb, out[5], c) | (out[8] > 1.0)
        n = REFINE_SUBSTEPS
        for _ in range(REFINE_ROUNDS):
            if every(where(need, False, True)):
                break
            sub = refined(V, pa, pb, pl, ya, yb, ua, ub, cmd, x, v, h, n, c)
            out = (
                where(need, sub[0], out[0]),
                where(need, sub[1], out[1]),
                where(need, sub[2], out[2]),
                where(need, sub[3], out[3]),
                where(need, sub[4], out[4]),
                where(need, sub[5], out[5]),
                where(need, sub[6], out[6]),
                where(need, sub[7], out[7]),
                where(need, sub[8], out[8]),
            )
            need = need & (sub[8] > 1.0)
            n = n * REFINE_SUBSTEPS
        return out

    def force(pa, pb, v, c):
        """cylinder_force: A_p (p_A - alpha p_B) - F_f(v) (friction_force), same expressions."""
        coulomb = c[_F_C] + c[_F_P] * maximum(pa + pb, 0.0)
        breakaway = coulomb + c[_F_BRK]
        q = v / c[_V_ST]
        stribeck = coulomb + (breakaway - coulomb) * exp(-(q * q))
        return c[_AP] * (pa - c[_ALPHA] * pb) - (stribeck * tanh(v / c[_V_C]) + c[_C_V] * v)

    return step, force, rhs, single_step, (flow_jacobian, flow_jacobian_fd)


# -- primitives ---------------------------------------------------------------------------------


def _scalar_softplus(t):
    a = abs(t)
    return (t if t > 0.0 else 0.0) + (math.log1p(math.exp(-a)) if a < 40.0 else 0.0)


def _scalar_logistic(t):
    return 0.5 + 0.5 * math.tanh(0.5 * t)


def _scalar_softplus_slope(t):
    a = abs(t)
    e = math.exp(-a)
    value = (t if t > 0.0 else 0.0) + (math.log1p(e) if a < 40.0 else 0.0)
    return value, (1.0 if t > 0.0 else e) / (1.0 + e)


def _scalar_clip(a, lo, hi):
    return lo if a < lo else (hi if a > hi else a)


def _scalar_where(cond, a, b):
    return a if cond else b


def _scalar_maximum(a, b):
    return b if a < b else a


def _scalar_matrix(n, m):
    return [[0.0] * m for _ in range(n)]


def _elementwise(fn):
    def apply(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        return np.fromiter(map(fn, a.ravel().tolist()), float, a.size).reshape(a.shape)

    return apply


def _array_softplus_slope(t):
    a = np.asarray(t, dtype=float)
    pairs = [_scalar_softplus_slope(x) for x in a.ravel().tolist()]
    value = np.fromiter((v for v, _ in pairs), float, a.size).reshape(a.shape)
    return value, np.fromiter((s for _, s in pairs), float, a.size).reshape(a.shape)


def _array_clip(a, lo, hi):
    return np.minimum(np.maximum(a, lo), hi)


def _array_matrix(n, m):
    return [[0.0] * m for _ in range(n)]


_SCALAR_PRIMITIVES = (
    math.exp,
    math.sqrt,
    math.tanh,
    _scalar_softplus,
    _scalar_logistic,
    _scalar_softplus_slope,
    _scalar_clip,
    _scalar_maximum,
    _scalar_where,
    abs,
    bool,
    _scalar_matrix,
)
step_kernel, cylinder_force_kernel, rhs_kernel, single_step_kernel, _jacobians = _make_kernels(
    *_SCALAR_PRIMITIVES
)
flow_jacobian_kernel, flow_jacobian_fd_kernel = _jacobians
flow_jacobian_kernel.__doc__ = """The oil flows and their Jacobian in closed form on plain
floats: ``flow_jacobian_kernel(V, p_A, p_B, p_L, y_A, y_B, u_A, u_B, r_A, r_A', r_B, r_B',
r_L, r_L', step_constants(p))`` (the densities and their slopes at the state) returns (g, J,
the case drains' slopes, the charge relief's slope); ``flow_jacobian_fd_kernel`` the same by
forward differences."""
step_kernel_fd = _make_kernels(*_SCALAR_PRIMITIVES, forward_differences=True)[0]
step_kernel_fd.__doc__ = """:func:`step_kernel` linearised by the forward-difference
Jacobian (the step before the closed form; the benchmark's comparison)."""
step_kernel.__doc__ = """One :func:`linearly_implicit_step` on plain floats.

``step_kernel(V, p_A, p_B, p_L, y_A, y_B, u_A, u_B, V_d, x, v, dt, step_constants(p))``
returns the eight next states and the step's error as a fraction of its tolerance
(hydraulics.step_error; above 1 where even the finest sub-steps missed it). The Jacobian is
that of the oil flows (the network that ``rhs_kernel`` divides by the nodes' compliances), in
closed form (``flow_jacobian_kernel``); the displacement row is decoupled and the remaining
7 x 7 is eliminated pistons and reliefs first, without pivoting.
"""
cylinder_force_kernel.__doc__ = """:func:`cylinder_force` on plain floats:
``cylinder_force_kernel(p_A, p_B, v, step_constants(p))``."""
single_step_kernel.__doc__ = """:func:`step_kernel` without its sub-steps: the one linearly-implicit
step and its error estimate (hydraulics.step_error), as :func:`step_kernel` returns them."""

step_kernel_batch, cylinder_force_kernel_batch, rhs_kernel_batch, _, _ = _make_kernels(
    _elementwise(math.exp),
    np.sqrt,
    _elementwise(math.tanh),
    _elementwise(_scalar_softplus),
    _elementwise(_scalar_logistic),
    _array_softplus_slope,
    _array_clip,
    np.maximum,
    np.where,
    np.abs,
    np.all,
    _array_matrix,
)
step_kernel_batch.__doc__ = """:func:`step_kernel` over 1-D arrays of machines (same bits)."""
cylinder_force_kernel_batch.__doc__ = """:func:`cylinder_force_kernel` over 1-D arrays."""
