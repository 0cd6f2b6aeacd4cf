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

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from hydraulics.charge import (
    ATMOSPHERE_PA,
    ChargeParams,
    charge_capacitance,
    charge_supply_flow,
)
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


# Perturbation scale per state for the finite-difference Jacobian (reference step only).
_FD_SCALE = np.array([1e-9, 1.0, 1.0, 1.0, 1e-6, 1e-6])


def linearly_implicit_step(
    state: np.ndarray, disp_cmd_m3: float, x_m: float, v_mps: float, dt_s: float, p: HydraulicParams
) -> np.ndarray:
    """One linearly-implicit (Rosenbrock-Euler) step x+ = x + (I - h J)^-1 h f(x).

    Stable on the stiff valve modes (eigenvalues near -1e4 1/s) at dt = 1 ms; J is the analytic
    Jacobian of :func:`derivatives` (see :func:`step_kernel`). x and v are held over the step.
    A state of shape (N_STATES,) with scalar inputs takes the plain-float fast path; anything
    with leading batch axes (inputs broadcast against them) goes through the same arithmetic on
    arrays, so a machine stepped in a batch gives the same bits as stepped alone.
    """
    s = np.asarray(state, dtype=float)
    c = step_constants(p)
    if s.shape == (N_STATES,) and all(np.ndim(a) == 0 for a in (disp_cmd_m3, x_m, v_mps)):
        return np.array(
            step_kernel(*s.tolist(), float(disp_cmd_m3), float(x_m), float(v_mps), dt_s, c)
        )
    shape = np.broadcast_shapes(s.shape[:-1], np.shape(disp_cmd_m3), np.shape(x_m), np.shape(v_mps))
    flat = np.broadcast_to(s, shape + (N_STATES,)).reshape(-1, N_STATES)
    args = [np.broadcast_to(a, shape).reshape(-1).astype(float) for a in (disp_cmd_m3, x_m, v_mps)]
    cols = step_kernel_batch(*(flat[:, i].copy() for i in range(N_STATES)), *args, dt_s, c)
    return np.stack(cols, axis=-1).reshape(shape + (N_STATES,))


def linearly_implicit_step_fd(
    state: np.ndarray, disp_cmd_m3: float, x_m: float, v_mps: float, dt_s: float, p: HydraulicParams
) -> np.ndarray:
    """The reference step: same scheme, J by one batched finite-difference call of
    :func:`derivatives` and a dense solve (the original implementation, kept as the reference;
    some 15x slower than the fast path)."""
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


# -- fast path ----------------------------------------------------------------------------------
#
# The step below is written once, as a factory over a handful of primitive operations, and built
# twice: with plain-float operations (``math`` and conditional expressions: one machine inside a
# MuJoCo callback, where numpy's per-call overhead on 6-element arrays was most of the step) and
# with numpy operations over 1-D arrays (many machines at once). Both evaluate the same
# expressions in the same order with IEEE double arithmetic, and the array form calls the same
# ``math`` functions element by element for exp/expm1/log1p/tanh (numpy's SIMD versions may
# differ from libm in the last bit), so the two give identical bits.

_ATMOSPHERE_PA = ATMOSPHERE_PA
_GAS_KNEE_PA = 0.2e5  # hydraulics.charge.charge_capacitance: gas switch-on width


class StepConstants(tuple):
    """Every number the fast step needs, computed once from :class:`HydraulicParams`."""

    __slots__ = ()


_CONSTANTS: dict[int, tuple[HydraulicParams, StepConstants]] = {}


def step_constants(p: HydraulicParams) -> StepConstants:
    """The constants of :func:`step_kernel` for ``p`` (cached per parameter object)."""
    hit = _CONSTANTS.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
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
    p0_abs = ch.accumulator_precharge_pa + _ATMOSPHERE_PA
    c = StepConstants(
        (
            pump.displacement_max_m3,  # 0 vmax
            pump.swash_rate_max_per_s * pump.displacement_max_m3,  # 1 rate_max
            1.0 / pump.tau_s,  # 2
            pump.speed_rev_s,  # 3 n
            pump.cross_port_leakage_m3_s_pa + cyl.internal_leakage_m3_s_pa,  # 4 both leakages
            a_p,  # 5
            alpha * a_p,  # 6
            cyl.stroke_m,  # 7
            cyl.line_volume_m3 + cyl.dead_volume_m3,  # 8 volume at the end of the stroke
            cv.flow_coefficient_m3_s_sqrt_pa,  # 9
            cv.laminar_pa * cv.laminar_pa,  # 10
            -1.0 / rv.smoothing_pa,  # 11
            rv.setting_pa,  # 12
            rv.conductance_m3_s_pa * rv.smoothing_pa,  # 13
            rv.conductance_m3_s_pa,  # 14
            ch.relief_setting_pa,  # 15
            1.0 / ch.relief_smoothing_pa,  # 16
            ch.relief_conductance_m3_s_pa * ch.relief_smoothing_pa,  # 17
            ch.relief_conductance_m3_s_pa,  # 18
            pump.speed_rev_s * ch.pump_displacement_m3,  # 19 charge pump flow
            ch.line_volume_m3 / p.bulk_modulus_pa,  # 20 charge line compliance
            ch.accumulator_gas_volume_m3 * p0_abs,  # 21
            p0_abs,  # 22
            fl.bulk_modulus_pa,  # 23
            fl.vapour_pressure_pa,  # 24
            -1.0 / fl.cavitation_knee_pa,  # 25
            fl.bulk_modulus_pa / fl.cavitation_knee_pa,  # 26
            cv.pilot_ratio,  # 27
            cv.pilot_ratio * (0.1 * cv.opening_span_pa),  # 28 pilot ratio x smoothing width
            1.0 / (0.1 * cv.opening_span_pa),  # 29
            cv.cracking_pa,  # 30
            1.0 / cv.opening_span_pa,  # 31
            cv.poppet_tau_s,  # 32
            fr.coulomb_n,  # 33
            fr.breakaway_n - fr.coulomb_n,  # 34
            fr.stribeck_velocity_mps,  # 35
            fr.coulomb_velocity_mps,  # 36
            fr.viscous_n_s_m,  # 37
            fr.pressure_coefficient_m2,  # 38
            alpha,  # 39
        )
    )
    if len(_CONSTANTS) > 256:
        _CONSTANTS.clear()
    _CONSTANTS[id(p)] = (p, c)
    return c


def _make_kernels(
    exp, expm1, log1p, tanh, sqrt, clip, maximum, where, absolute, pair, jit=lambda f: f
):
    """Build (step, force) from primitive operations; see the comment above.

    ``pair(fn, args_a, args_b, shared)`` returns ``(fn(*args_a, *shared), fn(*args_b,
    *shared))``; the array form stacks the two argument sets and calls ``fn`` once (the valve
    sides A and B are the same expressions), which halves the number of numpy calls there.
    ``pair=None`` calls the two sides directly, and ``jit`` compiles the inner functions:
    numba's form (no function passed as an argument, so the compiled code can be cached).
    """

    @jit
    def softplus(t):
        # log(1 + e^t) without overflow, and its derivative (the logistic function).
        e = exp(-absolute(t))
        r = 1.0 / (1.0 + e)
        return maximum(t, 0.0) + log1p(e), where(t >= 0.0, r, e * r)

    if pair is None:

        @jit
        def softplus2(a, b):
            return softplus(a), softplus(b)

    else:

        def softplus2(a, b):
            return pair(softplus, (a,), (b,), ())

    @jit
    def side(p, q, s, hv, pl, hk4, c6, c):
        """One line (p, its poppet s, h / its volume) against the other line q: POCV flow
        (check_valve_flow), relief to L (relief_flow), bulk modulus, poppet target
        (check_valve_target_opening) and the derivatives of each."""
        cd, lam2, neg_inv_rw, r_set, r_cond_w, r_cond = c[9], c[10], c[11], c[12], c[13], c[14]
        bulk, p_vap, neg_inv_knee, bulk_knee = c[23], c[24], c[25], c[26]
        pilot, pilot_pw, inv_pilot_w, crack, inv_span = c[27], c[28], c[29], c[30], c[31]
        d = pl - p
        dd = d * d
        u = dd + lam2
        cs4 = cd / sqrt(sqrt(u))
        o = cs4 * d
        opening = clip(s, 0.0, 1.0)
        # A poppet held at full opening (clamped) is saturated: no coupling through its
        # opening, as in the forward-difference Jacobian this replaces. Coupling it makes
        # the step fight the clamp: 57 instead of 17 bar against dt/8 in the 100 kg
        # limit cycle of lower-fast.
        ds = o * ((s >= 0.0) & (s < 1.0))
        (sp_r, sg_r), (sp_p, sg_p) = softplus2((d + r_set) * neg_inv_rw, (q - pl) * inv_pilot_w)
        em = expm1(maximum(p - p_vap, 0.0) * neg_inv_knee)
        hk = bulk * maximum(-em, 1e-3) * hv
        hdk = bulk_knee * (1.0 + em) * (-em > 1e-3) * hv
        z = (d + pilot_pw * sp_p - crack) * inv_span
        zc = clip(z, 0.0, 1.0)
        g = (zc * zc * (3.0 - 2.0 * zc) - s) * hk4
        dz = z * (1.0 - z) * c6 * ((z > 0.0) & (z < 1.0))
        a_other = dz * (pilot * sg_p)
        return (
            opening * o,
            opening * (cs4 * (1.0 - 0.5 * dd / u)),
            ds,
            r_cond_w * sp_r,
            r_cond * sg_r,
            hk,
            hdk,
            g,
            -dz,
            a_other,
            dz - a_other,
        )

    if pair is None:

        @jit
        def side2(line_a, line_b, shared):
            return side(*(line_a + shared)), side(*(line_b + shared))

    else:

        def side2(line_a, line_b, shared):
            return pair(side, line_a, line_b, shared)

    def step(V, pa, pb, pl, sa, sb, cmd, x, v, h, c):
        vmax, rate_max, inv_tau_p, n, kk = c[0], c[1], c[2], c[3], c[4]
        a_p, alpha_ap, stroke, base = c[5], c[6], c[7], c[8]
        c_set, inv_cw, c_cond_w, c_cond, q_charge = c[15], c[16], c[17], c[18], c[19]
        c_line, v0p0, p0_abs = c[20], c[21], c[22]
        p_vap, inv_span, tau_s = c[24], c[31], c[32]
        m44 = 1.0 + h / tau_s
        hk4 = h / (tau_s * m44)
        c6 = 6.0 * h * inv_span / (tau_s * m44)

        # Pump displacement (displacement_rate): d0 straight from its decoupled row.
        r = (clip(cmd, -vmax, vmax) - V) * inv_tau_p
        d0 = clip(r, -rate_max, rate_max) * where(
            (r > -rate_max) & (r < rate_max), h / (1.0 + h * inv_tau_p), h
        )
        q_net = n * V - kk * (pa - pb)  # pump B -> A less cross-port and piston leakage
        xc = clip(x, 0.0, stroke)
        side_a, side_b = side2(
            (pa, pb, sa, h / (base + a_p * xc)),
            (pb, pa, sb, h / (base + alpha_ap * (stroke - xc))),
            (pl, hk4, c6, c),
        )
        ql_a, g_a, ds_a, qr_a, rc_a, hk_a, hdk_a, g4, a41, a42, a43 = side_a
        ql_b, g_b, ds_b, qr_b, rc_b, hk_b, hdk_b, g5, a52, a51, a53 = side_b
        # Chambers A and B: h f and h J (rows 1 and 2).
        q_a = q_net - a_p * v + ql_a - qr_a
        gr_a = g_a + rc_a
        hf1 = hk_a * q_a
        hj11 = hdk_a * q_a - hk_a * (kk + gr_a)
        hj14 = hk_a * ds_a
        q_b = alpha_ap * v - q_net + ql_b - qr_b
        gr_b = g_b + rc_b
        hf2 = hk_b * q_b
        hj22 = hdk_b * q_b - hk_b * (kk + gr_b)
        hj25 = hk_b * ds_b
        # Charge line (charge_supply_flow, charge_capacitance): row 3.
        sp_c, sg_c = softplus((pl - c_set) * inv_cw)
        q_l = (q_charge - c_cond_w * sp_c) - (ql_a + ql_b - qr_a - qr_b)
        p_abs = maximum(pl + _ATMOSPHERE_PA, 0.2 * _ATMOSPHERE_PA)
        gas_on = 1.0 / (1.0 + exp((p0_abs - p_abs) / _GAS_KNEE_PA))
        gas = v0p0 / (p_abs * p_abs)
        c_l = c_line + gas_on * gas
        hic = h / c_l
        dc_l = (gas_on * (1.0 - gas_on) / _GAS_KNEE_PA * gas - gas_on * (2.0 * gas / p_abs)) * (
            pl + _ATMOSPHERE_PA > 0.2 * _ATMOSPHERE_PA
        )
        hf3 = hic * q_l
        hj31 = hic * gr_a
        hj32 = hic * gr_b
        hj33 = hic * (-c_cond * sg_c - gr_a - gr_b) - hf3 * dc_l / c_l
        hj34 = -(hic * ds_a)
        hj35 = -(hic * ds_b)

        # Solve (I - h J) d = h f: row 0 gave d0; rows 4, 5 (poppets) give d_sA, d_sB affine in
        # the pressure steps (g + a d); the rest is 3 x 3 (Cramer's rule).
        m11 = 1.0 - hj11 - hj14 * a41
        m12 = -(hk_a * kk) - hj14 * a42
        m13 = -(hk_a * gr_a) - hj14 * a43
        r1 = hf1 + hk_a * n * d0 + hj14 * g4
        m21 = -(hk_b * kk) - hj25 * a51
        m22 = 1.0 - hj22 - hj25 * a52
        m23 = -(hk_b * gr_b) - hj25 * a53
        r2 = hf2 - hk_b * n * d0 + hj25 * g5
        m31 = -hj31 - hj34 * a41 - hj35 * a51
        m32 = -hj32 - hj34 * a42 - hj35 * a52
        m33 = 1.0 - hj33 - hj34 * a43 - hj35 * a53
        r3 = hf3 + hj34 * g4 + hj35 * g5
        c11 = m22 * m33 - m23 * m32
        c12 = m23 * m31 - m21 * m33
        c13 = m21 * m32 - m22 * m31
        det = m11 * c11 + m12 * c12 + m13 * c13
        d1 = (r1 * c11 + r2 * (m13 * m32 - m12 * m33) + r3 * (m12 * m23 - m13 * m22)) / det
        d2 = (r1 * c12 + r2 * (m11 * m33 - m13 * m31) + r3 * (m13 * m21 - m11 * m23)) / det
        d3 = (r1 * c13 + r2 * (m12 * m31 - m11 * m32) + r3 * (m11 * m22 - m12 * m21)) / det
        # clamp_state
        return (
            clip(V + d0, -vmax, vmax),
            maximum(pa + d1, p_vap),
            maximum(pb + d2, p_vap),
            maximum(pl + d3, p_vap),
            clip(sa + (g4 + a41 * d1 + a42 * d2 + a43 * d3), 0.0, 1.0),
            clip(sb + (g5 + a51 * d1 + a52 * d2 + a53 * d3), 0.0, 1.0),
        )

    def force(pa, pb, v, c):
        """cylinder_force: A_p (p_A - alpha p_B) - F_f(v) (friction_force), same expressions."""
        a_p = c[5]
        f_c, f_brk, v_st, v_c, c_v, f_p, alpha = c[33:40]
        coulomb = f_c + f_p * maximum(pa + pb, 0.0)
        breakaway = coulomb + f_brk
        q = v / v_st
        stribeck = coulomb + (breakaway - coulomb) * exp(-(q * q))
        return a_p * (pa - alpha * pb) - (stribeck * tanh(v / v_c) + c_v * v)

    return step, force


def _scalar_clip(a, lo, hi):
    return lo if a < lo else (hi if a > hi else a)


def _scalar_where(cond, a, b):
    return a if cond else b


def _scalar_maximum(a, b):
    return b if a < b else a


def _elementwise(fn):
    def apply(a: np.ndarray) -> np.ndarray:
        return np.fromiter(map(fn, a.ravel().tolist()), float, a.size).reshape(a.shape)

    return apply


def _array_clip(a, lo, hi):
    return np.minimum(np.maximum(a, lo), hi)


def _array_pair(fn, a, b, shared):
    out = fn(*(np.array((x, y)) for x, y in zip(a, b)), *shared)
    return tuple(o[0] for o in out), tuple(o[1] for o in out)


step_kernel, cylinder_force_kernel = _make_kernels(
    math.exp,
    math.expm1,
    math.log1p,
    math.tanh,
    math.sqrt,
    _scalar_clip,
    _scalar_maximum,
    _scalar_where,
    abs,
    None,
)
step_kernel.__doc__ = """One :func:`linearly_implicit_step` on plain floats.

``step_kernel(V, p_A, p_B, p_L, s_A, s_B, V_d, x, v, dt, step_constants(p))`` returns the six
next states as a tuple, clamped as :func:`clamp_state` does. The Jacobian is analytic; the
linear solve uses its structure (the displacement row is decoupled, the poppet rows are
eliminated into the pressures) and Cramer's rule on the remaining 3 x 3.
"""
cylinder_force_kernel.__doc__ = """:func:`cylinder_force` on plain floats:
``cylinder_force_kernel(p_A, p_B, v, step_constants(p))``."""

step_kernel_batch, cylinder_force_kernel_batch = _make_kernels(
    _elementwise(math.exp),
    _elementwise(math.expm1),
    _elementwise(math.log1p),
    _elementwise(math.tanh),
    np.sqrt,
    _array_clip,
    np.maximum,
    np.where,
    np.abs,
    _array_pair,
)
step_kernel_batch.__doc__ = """:func:`step_kernel` over 1-D arrays of machines (same bits)."""
cylinder_force_kernel_batch.__doc__ = """:func:`cylinder_force_kernel` over 1-D arrays."""


def clamp_state(state: np.ndarray, p: HydraulicParams) -> np.ndarray:
    """Keep pressures above the vapour floor and poppet openings in [0, 1]."""
    out = np.array(state, dtype=float)
    floor = p.fluid.vapour_pressure_pa
    out[..., P_A : P_L + 1] = np.maximum(out[..., P_A : P_L + 1], floor)
    out[..., S_A:] = np.clip(out[..., S_A:], 0.0, 1.0)
    vmax = p.pump.displacement_max_m3
    out[..., DISP] = np.clip(out[..., DISP], -vmax, vmax)
    return out
