"""The displacement-controlled circuit of the paper's Fig. 1, as pure functions.

State (last axis of every state array, so that many machines can be stepped at once):

====  ================  ===========================================================
 idx  name              meaning
====  ================  ===========================================================
  0   disp_m3           pump displacement V [m^3/rev], positive delivers B -> A
  1   p_a_pa            cap-side pressure incl. line A [Pa gauge]
  2   p_b_pa            rod-side pressure incl. line B [Pa gauge]
  3   p_charge_pa       charge line / accumulator pressure p_L [Pa gauge]
  4   pocv_a_open       poppet opening of the check valve L -> A [0..1]
  5   pocv_b_open       poppet opening of the check valve L -> B [0..1]
====  ================  ===========================================================

Inputs: V_d (displacement command), x (piston position from retracted), v (piston velocity).
Nothing here knows MuJoCo; :mod:`hydraulics.actuator` couples it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from hydraulics.charge import ChargeParams, charge_capacitance, charge_supply_flow
from hydraulics.cylinder import CylinderParams, chamber_volumes
from hydraulics.fluid import FluidParams, effective_bulk_modulus
from hydraulics.friction import FrictionParams, friction_force
from hydraulics.parameters import Parameters, iter_parameters, param, replace_dotted
from hydraulics.pump import PumpParams, delivered_flow, displacement_rate
from hydraulics.valves import (
    CheckValveParams,
    ReliefValveParams,
    check_valve_flow,
    check_valve_target_opening,
    relief_flow,
)

STATE_NAMES = ("disp_m3", "p_a_pa", "p_b_pa", "p_charge_pa", "pocv_a_open", "pocv_b_open")
N_STATES = len(STATE_NAMES)
DISP, P_A, P_B, P_L, S_A, S_B = range(N_STATES)


@dataclass(frozen=True)
class HydraulicParams(Parameters):
    """Every parameter of the lift circuit; dotted names start with ``hydraulics.``."""

    bulk_modulus_pa: float = param(
        1.2e9,
        "Pa",
        "DESIGN section 5 (Table 1 set); effective, with hose compliance",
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

    def __post_init__(self) -> None:
        super().__post_init__()
        # One bulk modulus for the whole circuit: the fluid group carries it for its functions.
        if self.fluid.bulk_modulus_pa != self.bulk_modulus_pa:
            object.__setattr__(self, "fluid", _with_bulk(self.fluid, self.bulk_modulus_pa))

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


def _with_bulk(fluid: FluidParams, k: float) -> FluidParams:
    import dataclasses

    return dataclasses.replace(fluid, bulk_modulus_pa=k)


class Flows(NamedTuple):
    """Every flow of the circuit [m^3/s], for bookkeeping and energy accounting."""

    pump_b_to_a: np.ndarray
    internal_leak_a_to_b: np.ndarray
    pocv_l_to_a: np.ndarray
    pocv_l_to_b: np.ndarray
    relief_a_to_l: np.ndarray
    relief_b_to_l: np.ndarray
    charge_supply: np.ndarray

    @property
    def charge_line_out(self) -> np.ndarray:
        """Net flow the charge line gives to the lines A and B (POCVs less reliefs)."""
        return self.pocv_l_to_a + self.pocv_l_to_b - self.relief_a_to_l - self.relief_b_to_l


def flows(state: np.ndarray, p: HydraulicParams) -> Flows:
    """All valve, pump and leakage flows at ``state`` (shape (..., N_STATES))."""
    s = np.asarray(state)
    disp, p_a, p_b, p_l = s[..., DISP], s[..., P_A], s[..., P_B], s[..., P_L]
    return Flows(
        pump_b_to_a=delivered_flow(disp, p_a - p_b, p.pump),
        internal_leak_a_to_b=p.cylinder.internal_leakage_m3_s_pa * (p_a - p_b),
        pocv_l_to_a=check_valve_flow(s[..., S_A], p_l, p_a, p.pocv),
        pocv_l_to_b=check_valve_flow(s[..., S_B], p_l, p_b, p.pocv),
        relief_a_to_l=relief_flow(p_a, p_l, p.relief),
        relief_b_to_l=relief_flow(p_b, p_l, p.relief),
        charge_supply=charge_supply_flow(p_l, p.pump.speed_rev_s, p.charge),
    )


def derivatives(
    state: np.ndarray,
    disp_cmd_m3: np.ndarray,
    x_m: np.ndarray,
    v_mps: np.ndarray,
    p: HydraulicParams,
) -> np.ndarray:
    """d(state)/dt of the circuit; every argument broadcasts over leading (batch) axes.

    Pressure build-up is Eq. 5-6 with position-dependent volumes (Eq. 7-8 generalised) and the
    valve flows added:
        dp_A/dt = K(p_A)/V_A(x) [Q_pump - A_p v - k_Li dp + Q_LA - Q_rA]
        dp_B/dt = K(p_B)/V_B(x) [-Q_pump + alpha A_p v + k_Li dp + Q_LB - Q_rB]
    """
    s = np.asarray(state)
    q = flows(s, p)
    p_a, p_b, p_l = s[..., P_A], s[..., P_B], s[..., P_L]
    a_p = p.cylinder.piston_area_m2
    alpha = p.cylinder.area_ratio
    vol_a, vol_b = chamber_volumes(x_m, p.cylinder)
    k_a = effective_bulk_modulus(p_a, p.fluid)
    k_b = effective_bulk_modulus(p_b, p.fluid)

    out = np.empty(
        np.broadcast_shapes(
            s.shape,
            np.shape(x_m) + (N_STATES,),
            np.shape(v_mps) + (N_STATES,),
            np.shape(disp_cmd_m3) + (N_STATES,),
        )
    )
    out[..., DISP] = displacement_rate(s[..., DISP], disp_cmd_m3, p.pump)
    out[..., P_A] = (
        k_a
        / vol_a
        * (q.pump_b_to_a - a_p * v_mps - q.internal_leak_a_to_b + q.pocv_l_to_a - q.relief_a_to_l)
    )
    out[..., P_B] = (
        k_b
        / vol_b
        * (
            -q.pump_b_to_a
            + alpha * a_p * v_mps
            + q.internal_leak_a_to_b
            + q.pocv_l_to_b
            - q.relief_b_to_l
        )
    )
    c_l = charge_capacitance(p_l, p.charge, p.bulk_modulus_pa)
    out[..., P_L] = (q.charge_supply - q.charge_line_out) / c_l
    tau = p.pocv.poppet_tau_s
    out[..., S_A] = (check_valve_target_opening(p_a, p_b, p_l, p.pocv) - s[..., S_A]) / tau
    out[..., S_B] = (check_valve_target_opening(p_b, p_a, p_l, p.pocv) - s[..., S_B]) / tau
    return out


def cylinder_force(state: np.ndarray, v_mps: np.ndarray, p: HydraulicParams) -> np.ndarray:
    """Net force of both cylinders on the boom, positive extending: A_p (p_A - alpha p_B) - F_f.

    The pressure part is the right-hand side of Eq. 3 without the load; friction is the
    Coulomb-Stribeck-viscous curve of :func:`hydraulics.friction.friction_force`.
    """
    s = np.asarray(state)
    a_p = p.cylinder.piston_area_m2
    pressure_force = a_p * (s[..., P_A] - p.cylinder.area_ratio * s[..., P_B])
    return pressure_force - friction_force(v_mps, s[..., P_A], s[..., P_B], p.friction)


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


def initial_state(p: HydraulicParams, p_a_pa: float, p_b_pa: float | None = None) -> np.ndarray:
    """A state at rest: zero displacement, charge at its relief setting, POCVs closed."""
    s = np.zeros(N_STATES)
    s[P_L] = p.charge.relief_setting_pa
    s[P_B] = p.charge.relief_setting_pa if p_b_pa is None else p_b_pa
    s[P_A] = p_a_pa
    return s


def holding_pressure_a(load_force_n: float, p_b_pa: float, p: HydraulicParams) -> float:
    """p_A that holds F_L at rest: (F_L + alpha A_p p_B) / A_p (Eq. 3 with v = 0)."""
    a_p = p.cylinder.piston_area_m2
    return (load_force_n + p.cylinder.area_ratio * a_p * p_b_pa) / a_p


# Perturbation scale per state for the finite-difference Jacobian.
_FD_SCALE = np.array([1e-9, 1.0, 1.0, 1.0, 1e-6, 1e-6])


def linearly_implicit_step(
    state: np.ndarray, disp_cmd_m3: float, x_m: float, v_mps: float, dt_s: float, p: HydraulicParams
) -> np.ndarray:
    """One linearly-implicit (Rosenbrock-Euler) step x+ = x + (I - h J)^-1 h f(x).

    Stable on the stiff valve modes (eigenvalues near -1e4 1/s) at dt = 1 ms; J by one batched
    finite-difference evaluation of :func:`derivatives`. x and v are held over the step.
    """
    s = np.asarray(state, dtype=float)
    eps = _FD_SCALE
    batch = np.repeat(s[None, :], N_STATES + 1, axis=0)
    batch[1:] += np.diag(eps)
    f_all = derivatives(batch, disp_cmd_m3, x_m, v_mps, p)
    f0 = f_all[0]
    jac = ((f_all[1:] - f0) / eps[:, None]).T
    step = np.linalg.solve(np.eye(N_STATES) - dt_s * jac, dt_s * f0)
    out = s + step
    return clamp_state(out, p)


def clamp_state(state: np.ndarray, p: HydraulicParams) -> np.ndarray:
    """Keep pressures above the vapour floor and poppet openings in [0, 1]."""
    out = np.array(state, dtype=float)
    floor = p.fluid.vapour_pressure_pa
    out[..., P_A : P_L + 1] = np.maximum(out[..., P_A : P_L + 1], floor)
    out[..., S_A:] = np.clip(out[..., S_A:], 0.0, 1.0)
    vmax = p.pump.displacement_max_m3
    out[..., DISP] = np.clip(out[..., DISP], -vmax, vmax)
    return out
