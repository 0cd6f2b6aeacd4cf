"""The predictive governor's lines on hand-made states (skidsteer.run.control): the quadrant-III
mapping of Eq. 1 taken and left, the acceleration limit with its friction and hold terms,
its scale and its floor. Expected values are worked out here from the data sheet's numbers
(bore, rod, pump displacement and speed, seal friction); the shaper, the pump-lag inversion
and the pressure feedback are switched off so that each line shows alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics.circuit import HydraulicParams
from skidsteer.run.control import (
    PC_LIMITED,
    PC_MODE_III,
    PC_SCALE,
    PC_X_M,
    ControlParams,
    PredictiveControlParams,
    PredictiveVelocityController,
)

HP = HydraulicParams()
BARE = PredictiveControlParams(shaper_s=0.0, pump_lead=False, damping_per_bar=0.0)
V_MAX = HP.pump.displacement_max_m3
N = HP.pump.speed_rev_s
A_P = HP.cylinder.count * math.pi / 4.0 * HP.cylinder.bore_m**2  # cap side, both cylinders
ALPHA = 1.0 - (HP.cylinder.rod_m / HP.cylinder.bore_m) ** 2  # Eq. 2
T = ControlParams().period_s


def _controller() -> PredictiveVelocityController:
    return PredictiveVelocityController(HP, ControlParams(), BARE)


def _close(got: float, want: float, what: str, limit: float = 1e-12) -> None:
    err = abs(got - want) / max(abs(want), 1e-30)
    assert err < limit, (
        f"{what}: measured {got:.9g}, expected {want:.9g} ({err:.3g}, limit {limit:g})"
    )


def _velocity(disp_m3: float, quadrant: str) -> float:
    """Eq. 1: the cylinder speed a displacement gives, cap side fed (I, IV: v = n V / A_p)
    or rod side fed (III: v = n V / (alpha A_p))."""
    return N * disp_m3 / (A_P if quadrant in ("I", "IV") else ALPHA * A_P)


def test_the_iii_mapping_is_taken_before_the_switch_and_keeps_the_speed():
    """Lowering (V_d < 0), measured dp below the guard and the plan's dp predicted below
    -switch: the governor takes the III mapping, alpha V_d, whose speed in quadrant III is
    the speed V_d gave in IV (Eq. 1)."""
    ctl = _controller()
    planned = -0.6 * V_MAX
    pc = BARE
    out = ctl.govern_m3(planned, 0.5 * pc.guard_pa, -pc.switch_pa - 1e5)
    _close(out, ALPHA * planned, "III mapping alpha V_d")
    _close(_velocity(out, "III"), _velocity(planned, "IV"), "speed kept across the switch")
    assert ctl.state[PC_MODE_III] == 1.0


def test_the_iii_mapping_is_not_taken_above_the_guard_or_when_the_plan_stays_clear():
    pc = BARE
    planned = -0.6 * V_MAX
    for dp_meas, dp_plan in ((1.5 * pc.guard_pa, -pc.switch_pa - 1e5), (1e5, -pc.switch_pa + 1e4)):
        ctl = _controller()
        out = ctl.govern_m3(planned, dp_meas, dp_plan)
        _close(out, planned, f"I/IV mapping kept at dp {dp_meas:g}, plan {dp_plan:g}")
        assert ctl.state[PC_MODE_III] == 0.0


def test_the_iii_mapping_is_left_once_both_dp_are_back_above_the_guard():
    """In the III mapping the plan arrives alpha-mapped; leaving it divides by alpha (the
    IV command of the same speed); while either dp is below the guard the plan passes."""
    pc = BARE
    ctl = _controller()
    ctl.state[PC_MODE_III] = 1.0
    planned_iii = ALPHA * -0.5 * V_MAX
    _close(ctl.govern_m3(planned_iii, 2.0 * pc.guard_pa, 0.5 * pc.guard_pa), planned_iii, "stays")
    assert ctl.state[PC_MODE_III] == 1.0
    out = ctl.govern_m3(planned_iii, 2.0 * pc.guard_pa, 2.0 * pc.guard_pa)
    _close(out, planned_iii / ALPHA, "left: V_d / alpha")
    _close(_velocity(out, "IV"), _velocity(planned_iii, "III"), "speed kept on leaving")
    assert ctl.state[PC_MODE_III] == 0.0


def test_the_plan_is_alpha_mapped_in_iii_and_lifting_ends_it():
    ctl = _controller()
    ctl.state[PC_MODE_III] = 1.0
    ctl.state[PC_LIMITED] = -V_MAX  # no acceleration limit in the way
    now, _ = ctl.plan_m3(-0.5, [])
    _close(now, ALPHA * -0.5 * V_MAX, "plan in III: alpha x the I/IV command")
    ctl.govern_m3(0.2 * V_MAX, 50e5, 50e5)
    assert ctl.state[PC_MODE_III] == 0.0  # lifting: the I/IV mapping


def _limited_by_hand(prev_m3: float, load_n: float, p_low_pa: float, scale: float) -> float:
    """a_max = (F_hat - F_c - c_v v - A_p (floor + (1 - alpha) p_B)) / (F_hat / g), scaled,
    at least accel_min; the command may grow by a_max T in speed, A_p / n per m/s."""
    fr, pc = HP.friction, BARE
    speed = -prev_m3 * N / A_P
    hold = A_P * (pc.accel_floor_pa + (1.0 - ALPHA) * p_low_pa)
    acc = (load_n - fr.coulomb_n - fr.viscous_n_s_m * speed - hold) / (load_n / pc.gravity_mps2)
    acc = max(acc * scale, pc.accel_min_mps2)
    return prev_m3 - acc * T * A_P / N


@pytest.mark.parametrize("scale", [1.0, 0.4])
def test_the_acceleration_limit_with_its_friction_and_hold(scale):
    """Full-speed lowering asked from 0.3 V_max: the command grows by what gravity gives less
    the seal friction (Coulomb and viscous at the present speed) and the hold, scaled."""
    load, p_low = 40e3, 15e5
    ctl = _controller()
    ctl.state[PC_LIMITED] = prev = -0.3 * V_MAX
    ctl.state[PC_SCALE] = scale
    now, _ = ctl.plan_m3(-1.0, [], load, p_low)
    want = _limited_by_hand(prev, load, p_low, scale)
    # the step, not the command, is what the terms make: compare it
    _close(now - prev, want - prev, f"limited step at scale {scale}", 1e-9)
    _close(ctl.state[PC_LIMITED], want, "the limited command kept", 1e-12)
    assert -V_MAX < now < prev


def test_the_acceleration_limit_floor_and_slowing_down():
    """A load too small to accelerate against friction: the floor accel_min; slowing down
    (or lifting) is not limited."""
    ctl = _controller()
    ctl.state[PC_LIMITED] = prev = -0.3 * V_MAX
    now, _ = ctl.plan_m3(-1.0, [], 2.0e3, 15e5)
    want = prev - BARE.accel_min_mps2 * T * A_P / N
    _close(now - prev, want - prev, "floor step", 1e-9)
    ctl = _controller()
    ctl.state[PC_LIMITED] = -0.8 * V_MAX
    now, _ = ctl.plan_m3(-0.2, [], 40e3, 15e5)
    _close(now, -0.2 * V_MAX, "slowing down passes")


def test_the_scale_falls_while_the_plan_is_predicted_below_the_guard():
    ctl = _controller()
    pc = BARE
    ctl.govern_m3(-0.5 * V_MAX, 10e5, 0.5 * pc.guard_pa)
    _close(ctl.state[PC_SCALE], 1.0 - T / pc.scale_down_s, "scale down one sample")
    ctl.govern_m3(-0.5 * V_MAX, 10e5, 2.0 * pc.guard_pa)
    _close(ctl.state[PC_SCALE], 1.0 - T / pc.scale_down_s + T / pc.scale_up_s, "and up")
    assert np.isfinite(np.delete(ctl.state, PC_X_M)).all()  # PC_X_M: NaN, no position given


@pytest.mark.parametrize("boom_s", [0.0, 0.045])
def test_the_pitch_shaper_splits_a_step_into_quarters_at_its_offsets(boom_s):
    """A lifting step of the joystick (no acceleration limit on lifting) through the plan
    with the pitch shaper at 0.265 s: the command is the step's value times the share of the
    shaper's impulses already passed, at k - d - late, k + d - late, k - d + early and
    k + d + early (d the boom's ZV half-spacing; early what the 50 ms reference delay leaves
    ahead of it; each 1/4; the boom's pair alone when d = 0 merges them to halves)."""
    pc = PredictiveControlParams(
        shaper_s=boom_s, pitch_shaper_s=0.265, pump_lead=False, damping_per_bar=0.0
    )
    cp = ControlParams()
    ctl = PredictiveVelocityController(HP, cp, pc)
    d = round(boom_s / T)
    m = round(cp.reference_delay_s / T)
    spacing = round(0.265 / T)
    early = min(max(m - d - 1, 0), spacing // 2)  # the pump lead reads one sample more
    late = spacing - early
    assert (ctl.pitch_early, ctl.pitch_late) == (early, late)
    k_step, n = 20, 120
    u = np.where(np.arange(n + m + 1) >= k_step, 0.5, 0.0)  # the joystick as read
    full = ctl.planned_command_m3(0.5)  # the baseline's Eq. 1 command for 0.5
    offsets = (-d - late, d - late, -d + early, d + early)
    for k in range(n):
        now, _ = ctl.plan_m3(float(u[k]), [float(x) for x in u[k + 1 : k + 1 + m]], 20e3, 22e5)
        # without the pump lead the command is the shaped plan one sample ahead
        share = sum(0.25 for off in offsets if k + 1 + off >= k_step)
        if share:
            _close(now, share * full, f"sample {k}")
        else:
            assert now == 0.0, (k, now)


def test_the_end_cushion_stops_the_plan_at_its_margin():
    """Towards either end of the stroke the plan asks no more speed than the cushion's
    deceleration stops at its margin, v = sqrt(2 a d) with d the measured distance to the
    margin (Eq. 1 gives the command: V = A_p v / n); away from the end, and with no position
    measured, the demand passes."""
    pc = PredictiveControlParams(shaper_s=0.0, pump_lead=False, damping_per_bar=0.0)
    cp = ControlParams()
    a, margin = pc.cushion_mps2, pc.cushion_margin_m
    stroke = HP.cylinder.stroke_m
    full = V_MAX  # the joystick at 1: full displacement
    m = round(cp.reference_delay_s / T)
    for x_m, joystick, want in (
        (stroke - margin - 0.01, 1.0, A_P * math.sqrt(2 * a * 0.01) / N),
        (stroke - margin + 0.001, 1.0, 0.0),  # inside the margin: nothing further
        (stroke - 0.3, 1.0, full),
        (math.nan, 1.0, full),
        (margin + 0.004, -1.0, -A_P * math.sqrt(2 * a * 0.004) / N),
    ):
        ctl = PredictiveVelocityController(HP, cp, pc)
        ctl.state[PC_LIMITED] = -full if joystick < 0 else 0.0  # already lowering at speed
        now, _ = ctl.plan_m3(joystick, [joystick] * m, 20e3, 22e5, x_m)
        if want:
            _close(now, want, f"x = {x_m}", 1e-9)
        else:
            assert now == 0.0, (x_m, now)
    # with the boom's shaper and the pump lead, the plan's past (at full speed) must not carry
    # it past the limit: the lead's (V(k+1) - a V(k)) / (1 - a) of two limited values is one
    shaped = PredictiveVelocityController(HP, cp, PredictiveControlParams(damping_per_bar=0.0))
    for _ in range(40):
        shaped.plan_m3(1.0, [1.0] * m, 20e3, 22e5, 0.1)
    now, _ = shaped.plan_m3(1.0, [1.0] * m, 20e3, 22e5, stroke - margin - 0.01)
    _close(now, A_P * math.sqrt(2 * a * 0.01) / N, "shaped, near the top", 1e-9)
