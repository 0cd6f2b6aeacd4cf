"""Energy accounting of a run: pump shaft energy per quadrant, recovery, losses.

Integrated from the logged circuit state with the same pure flow functions the step uses
(trapezoidal rule over the 1 kHz samples). Every flow's loss is its oil times the fall of
the flow work phi(p) (:func:`hydraulics.fluid.flow_work_pa`), so that the account closes
for a compressible mixture too (:func:`energy_residual`). Sign convention: shaft power
n V (p_A - p_B) > 0 means the pump drives the oil (pumping, quadrants I and III); < 0 means the oil
drives the shaft (motoring, II and IV), energy the engine gets back.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hydraulics.charge import accumulator_compliance
from hydraulics.circuit import (
    DISP,
    P_A,
    P_B,
    P_L,
    S_A,
    S_B,
    Flows,
    HydraulicParams,
    flows,
    quadrant,
    stored_oil_m3,
)
from hydraulics.cylinder import chamber_volumes
from hydraulics.fluid import flow_work_pa, stored_energy_density
from hydraulics.friction import friction_force


def _integral(t: np.ndarray, p: np.ndarray) -> Any:
    """Trapezoidal integral over time (the last axis); for (M, T) one per machine, each row
    summed as the 1-D integral of that row is (contiguous rows: the same bits)."""
    if len(t) < 2:
        return 0.0 if np.ndim(p) == 1 else np.zeros(np.shape(p)[:-1])
    if np.ndim(p) == 1:
        return float(np.trapezoid(p, t))
    return np.trapezoid(np.ascontiguousarray(p), t, axis=-1)


def _step_sum(volume_m3: float, positions: tuple, works: tuple) -> Any:
    """Sum over the steps of volume x (change of position) x (mean of the work at its ends)."""
    total = 0.0
    for y, w in zip(positions, works, strict=True):
        total = total + np.sum(
            volume_m3 * np.diff(y, axis=-1) * 0.5 * (w[..., 1:] + w[..., :-1]), axis=-1
        )
    return float(total) if np.ndim(total) == 0 else total


def _accumulator_energy_j(p0_pa: np.ndarray, p1_pa: np.ndarray, params: HydraulicParams) -> Any:
    """The energy the accumulator's gas takes up from p0 to p1: the integral of phi dm over
    the oil it takes in (Gauss-Legendre, 32 points: the integrand is smooth)."""
    nodes, weights = np.polynomial.legendre.leggauss(32)
    mid, half = 0.5 * (p1_pa + p0_pa), 0.5 * (p1_pa - p0_pa)
    p = mid[..., None] + half[..., None] * nodes
    f = flow_work_pa(p, params.fluid) * accumulator_compliance(p, params.charge)
    return half * np.sum(f * weights, axis=-1)


def stored_energy_j(state: np.ndarray, x_m: np.ndarray, params: HydraulicParams) -> Any:
    """The energy the oil stores by compression in the chambers and lines, and in line L's
    hoses (:func:`hydraulics.fluid.stored_energy_density`), at each state; the accumulator's
    gas apart (:func:`energy_balance` counts its change)."""
    s = np.asarray(state)
    vol_a, vol_b = chamber_volumes(x_m, params.cylinder)
    fl = params.fluid
    return (
        vol_a * stored_energy_density(s[..., P_A], fl)
        + vol_b * stored_energy_density(s[..., P_B], fl)
        + params.charge.line_volume_m3 * stored_energy_density(s[..., P_L], fl)
    )


def energy_balance(
    t_s: np.ndarray,
    state: np.ndarray,
    v_mps: np.ndarray,
    load_force_n: np.ndarray,
    params: HydraulicParams,
    circuit_flows: Flows | None = None,
    friction_n: np.ndarray | None = None,
    x_m: np.ndarray | None = None,
) -> dict[str, Any]:
    """Energies in joules over the run; ``state`` (T, N_STATES), the rest (T,); or several
    machines at once, (M, T, N_STATES) and (M, T), giving an array of M energies per entry.
    ``circuit_flows`` = ``flows(state, params)`` and ``friction_n`` the seal friction, when
    the caller has them already; ``x_m`` the piston's position, for the stored energy.

    The circuit's account closes (:func:`energy_residual`): the shafts' work equals its losses,
    ``stored_energy_change_j`` and ``work_on_piston_j``. A throttle passing oil q from p_1
    to p_2 dissipates q (phi(p_1) - phi(p_2)) (:func:`hydraulics.fluid.flow_work_pa`: q dp where
    the oil is incompressible); a pump moving n V at its inlet's density does n V dp on its shaft
    but raises the oil's flow work by only q (phi(p_out) - phi(p_in)), the difference
    (``loss_pump_compression_j``) being the work of compressing the oil in its displacement
    chambers, which the port plate throttles away; flows to tank take their phi with them."""
    s = np.asarray(state)
    dp = s[..., P_A] - s[..., P_B]
    n = params.pump.speed_rev_s
    shaft = n * s[..., DISP] * dp
    quad = quadrant(s[..., DISP], dp)
    q = flows(s, params) if circuit_flows is None else circuit_flows
    p_a, p_b, p_l = s[..., P_A], s[..., P_B], s[..., P_L]
    fl = params.fluid
    w_a, w_b, w_l = flow_work_pa(p_a, fl), flow_work_pa(p_b, fl), flow_work_pa(p_l, fl)
    out: dict[str, Any] = {}
    for k, name in ((1, "I"), (2, "II"), (3, "III"), (4, "IV")):
        out[f"pump_shaft_quadrant_{name}_j"] = _integral(t_s, np.where(quad == k, shaft, 0.0))
    out["pump_shaft_net_j"] = _integral(t_s, shaft)
    out["recovered_motoring_j"] = -_integral(t_s, np.minimum(shaft, 0.0))
    charge_shaft = n * params.charge.pump_displacement_m3 * np.maximum(p_l, 0.0)
    out["charge_pump_shaft_j"] = _integral(t_s, charge_shaft)
    out["loss_charge_relief_j"] = _integral(t_s, q.charge_relief * w_l)
    out["loss_check_valves_j"] = _integral(
        t_s, q.pocv_l_to_a * (w_l - w_a) + q.pocv_l_to_b * (w_l - w_b)
    )
    out["loss_relief_valves_j"] = _integral(
        t_s, q.relief_a_to_l * (w_a - w_l) + q.relief_b_to_l * (w_b - w_l)
    )
    out["loss_leakage_j"] = _integral(t_s, q.internal_leak_a_to_b * (w_a - w_b))
    out["loss_case_drain_j"] = _integral(t_s, q.case_drain_a * w_a + q.case_drain_b * w_b)
    # The pilot pistons pass oil from the pilot line to L (through their orifices, doing work
    # on the poppets' springs on the way): counted from the pistons' own travel over each
    # step, V_x dy, at the step's mean flow work, since the piston is stiff and its rate at
    # the samples is not its mean rate over the steps between them.
    out["loss_pilot_pistons_j"] = _step_sum(
        params.pocv.pilot_swept_volume_m3, (s[..., S_A], s[..., S_B]), (w_b - w_l, w_a - w_l)
    )
    out["loss_pump_compression_j"] = _integral(
        t_s, shaft - q.pump_b_to_a * (w_a - w_b) + charge_shaft - q.charge_pump * w_l
    )
    if friction_n is None:
        friction_n = friction_force(v_mps, p_a, p_b, params.friction)
    out["loss_seal_friction_j"] = _integral(t_s, friction_n * v_mps)
    out["work_against_gravity_j"] = _integral(t_s, load_force_n * v_mps)
    if x_m is not None and np.shape(t_s)[0] >= 1:
        held = stored_energy_j(s, x_m, params)
        acc = _accumulator_energy_j(np.asarray(p_l[..., 0]), np.asarray(p_l[..., -1]), params)
        change = held[..., -1] - held[..., 0] + acc
        out["stored_energy_change_j"] = float(change) if np.ndim(change) == 0 else change
        # the chambers' pressure on the piston over each step's travel (mean of its ends)
        a_p = params.cylinder.piston_area_m2
        f_p = a_p * (p_a - params.cylinder.area_ratio * p_b)
        dx = np.diff(np.asarray(x_m), axis=-1)
        work = np.sum(0.5 * (f_p[..., 1:] + f_p[..., :-1]) * dx, axis=-1)
        out["work_on_piston_j"] = float(work) if np.ndim(work) == 0 else work
    return out


#: The losses outside the circuit: the seal's friction on the rod, the tyres' and the frame's
#: surge dampers (the frame on its tyres).
MECHANICAL_LOSSES = ("loss_seal_friction_j", "loss_tyre_damping_j", "loss_surge_damping_j")


def energy_residual(e: dict[str, Any]) -> Any:
    """The circuit's account [J]: what the shafts gave less the circuit's losses (every
    ``loss_*`` but the mechanical ones), the stored energy's change and the chambers' work on
    the piston; zero but for the integration's error."""
    supplied = e["pump_shaft_net_j"] + e["charge_pump_shaft_j"]
    named = sum(v for k, v in e.items() if k.startswith("loss_") and k not in MECHANICAL_LOSSES)
    return supplied - named - e["stored_energy_change_j"] - e["work_on_piston_j"]


def mechanical_residual(e: dict[str, Any]) -> Any:
    """The chambers' work on the piston less the mechanical losses (seal friction, the tyres'
    and surge dampers) and the work against gravity [J]: the boom's kinetic energy, the frame's
    spring and potential energy, and what the multibody integration makes of them (the
    circuit's account, :func:`energy_residual`, does not depend on it)."""
    lost = sum(e.get(k, 0.0) for k in MECHANICAL_LOSSES)
    return e["work_on_piston_j"] - lost - e["work_against_gravity_j"]


def oil_balance(
    t_s: np.ndarray, state: np.ndarray, x_m: np.ndarray, params: HydraulicParams
) -> dict[str, float]:
    """The circuit's oil account over a run [m^3 at atmospheric density]: the change in oil
    held (chambers and lines, charge line and accumulator), what crossed the boundary (charge
    pump in, charge relief and the pump's case drain out), their difference (``error_m3``:
    positive is oil created) and the oil the pump moved (the integral of |n V|), the scale to judge
    it by.

    The boundary flows are taken at the end of each step (the right-hand rule), as the
    linearly-implicit step applies them; ``state`` (T, N_STATES), ``x_m`` (T,)."""
    s = np.asarray(state)
    held = stored_oil_m3(s, x_m, params)
    q = flows(s, params)
    dt = np.diff(t_s)
    crossed = float(np.sum(q.boundary[1:] * dt))
    moved = _integral(t_s, np.abs(params.pump.speed_rev_s * s[:, DISP]))
    change = float(held[-1] - held[0])
    return {
        "held_change_m3": change,
        "boundary_m3": crossed,
        "error_m3": change - crossed,
        "moved_m3": float(moved),
    }
