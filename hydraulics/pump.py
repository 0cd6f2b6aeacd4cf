"""Over-centre variable-displacement pump with closed-loop displacement control.

Displacement V is in m^3 per revolution (the paper's cc/rev times 1e-6); positive V delivers from
line B into line A (lifting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param

# Rounding of the pressure limiter's ramp at both ends, as a fraction of its band.
LIMITER_ROUNDING = 0.1


@dataclass(frozen=True)
class PumpParams(Parameters):
    displacement_max_m3: float = param(
        28e-6,
        "m^3/rev",
        "DESIGN section 5: 28 cm^3/rev lift pump",
        ge=1e-6,  # the smallest closed-circuit pumps are some 5 cm^3/rev; below, no lift
        le=1e-3,
    )
    speed_rev_s: float = param(
        2800.0 / 60.0, "rev/s", "DESIGN section 5: 2800 rpm engine-driven", gt=0.0, le=200.0
    )
    tau_s: float = param(
        0.030, "s", "Table 1: pump pole 5.3 Hz (tau_p = 1 / (2 pi 5.3 Hz))", gt=0.0, le=1.0
    )
    swash_rate_max_per_s: float = param(
        10.0,
        "V_max/s",
        "assumed, typical: full swash swing limited to 0.1 s by the control valve",
        gt=0.0,
    )
    cross_port_leakage_m3_s_pa: float = param(
        0.2e-12,
        "m^3/(s Pa)",
        "assumed, typical: the valve plate's A-B leak, a small share (15 %) of a closed-circuit "
        "axial piston pump's leakage, most of which goes to its case (0.25 L/min at 210 bar)",
        ge=0.0,
        le=1e-9,
    )
    case_drain_m3_s_pa: float = param(
        1.24e-12,
        "m^3/(s Pa)",
        "assumed, typical: each line's leak to the pump case (pistons, slippers, valve plate); "
        "case drain 1-3 % of rated flow at full pressure, here 2 % of 78 L/min with one line "
        "at 210 bar (1.6 L/min)",
        ge=0.0,
        le=1e-9,
    )
    limiter_setting_pa: float = param(
        180e5,
        "Pa",
        "assumed, typical: pressure limiter set below the high-pressure relief (Danfoss H1 / "
        "Series 90 practice: some 30 bar under the HPRV) so that the relief rarely flows",
        gt=0.0,
    )
    limiter_band_pa: float = param(
        10e5,
        "Pa",
        "assumed, typical: pressure above the limiter's setting at which its spool has taken "
        "the whole servo flow (the limiter's regulation band, 5-15 bar)",
        gt=0.0,
    )


def limiter_share(p_a_pa: np.ndarray, p_b_pa: np.ndarray, p_l_pa: np.ndarray, pump: PumpParams):
    """(lambda_A, lambda_B): the share of the servo's flow each line's pressure limiter takes
    from the displacement control, a ramp from 0 at the setting (above the charge pressure, as
    the limiter's spool is referenced to it) to 1 a band above it, rounded at both ends."""
    w = LIMITER_ROUNDING * pump.limiter_band_pa
    out = []
    for p in (p_a_pa, p_b_pa):
        over = np.asarray(p) - np.asarray(p_l_pa) - pump.limiter_setting_pa
        ramp = w * (
            np.logaddexp(0.0, over / w) - np.logaddexp(0.0, (over - pump.limiter_band_pa) / w)
        )
        out.append(ramp / pump.limiter_band_pa)
    return out[0], out[1]


def displacement_rate(
    disp_m3: np.ndarray,
    disp_cmd_m3: np.ndarray,
    pump: PumpParams,
    p_a_pa: np.ndarray | float = 0.0,
    p_b_pa: np.ndarray | float = 0.0,
    p_l_pa: np.ndarray | float = 0.0,
) -> np.ndarray:
    """dV/dt: the displacement control's (V_d - V) / tau_p (paper, pump model), V_d saturated,
    slew-rate limited, overridden by the pressure limiters.

    Each line's limiter, once its pressure passes the setting, takes a share lambda of the
    servo's flow (:func:`limiter_share`) and drives the swash plate at the servo's full rate
    towards delivering into the other line (destroking a pump that pumps into that line):

        dV/dt = (1 - lambda_A - lambda_B) clip((V_d - V) / tau_p) + (lambda_B - lambda_A) r_max

    with r_max the slew limit. The limiter acts through the servo, so its dynamic is the
    servo's: a stalled pump destrokes at r_max and settles where the two shares balance.
    """
    vmax = pump.displacement_max_m3
    cmd = np.clip(disp_cmd_m3, -vmax, vmax)
    rate_max = pump.swash_rate_max_per_s * vmax
    control = np.clip((cmd - disp_m3) / pump.tau_s, -rate_max, rate_max)
    lam_a, lam_b = limiter_share(p_a_pa, p_b_pa, p_l_pa, pump)
    lam = np.minimum(lam_a + lam_b, 1.0)
    return (1.0 - lam) * control + (lam_b - lam_a) * rate_max


def delivered_flow(disp_m3: np.ndarray, dp_pa: np.ndarray, pump: PumpParams) -> np.ndarray:
    """Flow from line B to line A through the pump: Q = n V (Eq. 9) less cross-port leakage
    (the case drain, each line's leak to the pump case, leaves the loop: see
    :func:`hydraulics.circuit.flows`)."""
    return pump.speed_rev_s * disp_m3 - pump.cross_port_leakage_m3_s_pa * dp_pa
