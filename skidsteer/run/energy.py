"""Energy accounting of a run: pump shaft energy per quadrant, recovery, losses.

Integrated from the logged circuit state with the same pure flow functions the step uses
(trapezoidal rule over the 1 kHz samples). Sign convention: shaft power n V (p_A - p_B) > 0
means the pump drives the oil (pumping, quadrants I and III); < 0 means the oil drives the
shaft (motoring, II and IV), energy the engine gets back.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hydraulics.circuit import (
    DISP,
    P_A,
    P_B,
    P_L,
    Flows,
    HydraulicParams,
    flows,
    quadrant,
    stored_oil_m3,
)
from hydraulics.friction import friction_force


def _integral(t: np.ndarray, p: np.ndarray) -> Any:
    """Trapezoidal integral over time (the last axis); for (M, T) one per machine, each row
    summed as the 1-D integral of that row is (contiguous rows: the same bits)."""
    if len(t) < 2:
        return 0.0 if np.ndim(p) == 1 else np.zeros(np.shape(p)[:-1])
    if np.ndim(p) == 1:
        return float(np.trapezoid(p, t))
    return np.trapezoid(np.ascontiguousarray(p), t, axis=-1)


def energy_balance(
    t_s: np.ndarray,
    state: np.ndarray,
    v_mps: np.ndarray,
    load_force_n: np.ndarray,
    params: HydraulicParams,
    circuit_flows: Flows | None = None,
    friction_n: np.ndarray | None = None,
) -> dict[str, Any]:
    """Energies in joules over the run; ``state`` (T, N_STATES), the rest (T,); or several
    machines at once, (M, T, N_STATES) and (M, T), giving an array of M energies per entry.
    ``circuit_flows`` = ``flows(state, params)`` and ``friction_n`` the seal friction, when
    the caller has them already."""
    s = np.asarray(state)
    dp = s[..., P_A] - s[..., P_B]
    n = params.pump.speed_rev_s
    shaft = n * s[..., DISP] * dp
    quad = quadrant(s[..., DISP], dp)
    q = flows(s, params) if circuit_flows is None else circuit_flows
    p_a, p_b, p_l = s[..., P_A], s[..., P_B], s[..., P_L]
    out: dict[str, Any] = {}
    for k, name in ((1, "I"), (2, "II"), (3, "III"), (4, "IV")):
        out[f"pump_shaft_quadrant_{name}_j"] = _integral(t_s, np.where(quad == k, shaft, 0.0))
    out["pump_shaft_net_j"] = _integral(t_s, shaft)
    out["recovered_motoring_j"] = -_integral(t_s, np.minimum(shaft, 0.0))
    out["charge_pump_shaft_j"] = _integral(
        t_s, n * params.charge.pump_displacement_m3 * np.maximum(p_l, 0.0)
    )
    charge_relief = n * params.charge.pump_displacement_m3 - q.charge_supply
    out["loss_charge_relief_j"] = _integral(t_s, charge_relief * np.maximum(p_l, 0.0))
    out["loss_check_valves_j"] = _integral(
        t_s, q.pocv_l_to_a * (p_l - p_a) + q.pocv_l_to_b * (p_l - p_b)
    )
    out["loss_relief_valves_j"] = _integral(
        t_s, q.relief_a_to_l * (p_a - p_l) + q.relief_b_to_l * (p_b - p_l)
    )
    k_leak = params.pump.cross_port_leakage_m3_s_pa + params.cylinder.internal_leakage_m3_s_pa
    out["loss_leakage_j"] = _integral(t_s, k_leak * dp * dp)
    if friction_n is None:
        friction_n = friction_force(v_mps, p_a, p_b, params.friction)
    out["loss_seal_friction_j"] = _integral(t_s, friction_n * v_mps)
    out["work_against_gravity_j"] = _integral(t_s, load_force_n * v_mps)
    return out


def oil_balance(
    t_s: np.ndarray, state: np.ndarray, x_m: np.ndarray, params: HydraulicParams
) -> dict[str, float]:
    """The circuit's oil account over a run [m^3 at atmospheric density]: the change in oil
    held (chambers and lines, charge line and accumulator), what crossed the boundary (charge
    pump in, charge relief out), their difference (``error_m3``: positive is oil created)
    and the oil the pump moved (the integral of |n V|), the scale to judge it by.

    The boundary flows are taken at the end of each step (the right-hand rule), as the
    linearly-implicit step applies them; ``state`` (T, N_STATES), ``x_m`` (T,)."""
    s = np.asarray(state)
    held = stored_oil_m3(s, x_m, params)
    q = flows(s, params)
    dt = np.diff(t_s)
    crossed = float(np.sum(q.charge_supply[1:] * dt))
    moved = _integral(t_s, np.abs(params.pump.speed_rev_s * s[:, DISP]))
    change = float(held[-1] - held[0])
    return {
        "held_change_m3": change,
        "boundary_m3": crossed,
        "error_m3": change - crossed,
        "moved_m3": float(moved),
    }
