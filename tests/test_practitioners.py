"""The practitioners' feedback controllers (skidsteer/run/practitioners.py): their tuning rules
computed here from the circuit's numbers, their laws on hand-made inputs, and what they do to
the cycle as docs/controllers.md reports it (realistic sensors, seed 1; margins so that a
changed result is noticed, not a rounding)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skidsteer.run.control_sample import IO_COLUMNS
from skidsteer.run.controller import ControlInputs, ControllerSetup
from skidsteer.run.params import RunParams
from skidsteer.run.practitioners import CrossPortLeak, DpSlope, PressurePI
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import control_metrics

RP = RunParams()
VMAX = 28e-6  # m^3/rev
N_REV_S = 2800.0 / 60.0
A_A = 2 * math.pi / 4 * 0.0635**2  # two 63.5 mm bores
A_B = A_A * (1 - (0.0381 / 0.0635) ** 2)  # less the 38.1 mm rods
V_FULL = N_REV_S * VMAX / A_A  # the I/IV full speed, m/s


def setup(n: int = 1) -> ControllerSetup:
    return ControllerSetup(n, RP, 0.005, VMAX, V_FULL, np.zeros((n, 6)), ())


def inputs(joystick: float, p_a_pa: float, p_b_pa: float = 20e5) -> ControlInputs:
    io = np.zeros((1, len(IO_COLUMNS) + 1))
    s = ControlInputs(io)
    s.joystick[:] = joystick
    s.p_a_meas_pa[:] = p_a_pa
    s.p_b_meas_pa[:] = p_b_pa
    return s


def test_the_cross_port_leak_is_merritts_damping_rule():
    c = CrossPortLeak()
    c.start(setup())
    # the chamber volumes at 0.575 m: 1 L line + 50 cm^3 dead volume + the swept volume
    v_a = 1e-3 + 50e-6 + A_A * 0.575
    v_b = 1e-3 + 50e-6 + A_B * (0.63 - 0.575)
    k_h = 1.2e9 * (A_A**2 / v_a + A_B**2 / v_b)
    k_ce = 2 * 0.5 * A_A**2 / math.sqrt(k_h * 9.5e3)
    assert c.gain_m3_per_pa == pytest.approx(k_ce / N_REV_S, rel=1e-9)
    assert c.gain_m3_per_pa * 1e5 / VMAX == pytest.approx(0.0062, abs=0.0001)  # as documented
    assert c.lp_s == pytest.approx(math.sqrt(9.5e3 / k_h), rel=1e-9)


def test_the_cross_port_leak_passes_the_ringing_and_never_lifts():
    c = CrossPortLeak()
    c.start(setup())
    ff = -0.5 * VMAX
    assert c.command_m3(inputs(-0.5, 60e5))[0] == pytest.approx(ff)  # the low-pass starts at dp
    # dp 10 bar up in one sample: the high-pass passes (1 - T / lp) of it
    got = c.command_m3(inputs(-0.5, 70e5))[0]
    assert got == pytest.approx(ff - c.gain_m3_per_pa * 10e5, rel=1e-12)
    # a rise (the boom braking) asks for more lowering; a big drop is cut at zero, never lifting
    assert c.command_m3(inputs(-0.5, -5000e5))[0] == 0.0
    assert c.command_m3(inputs(0.5, 60e5))[0] == pytest.approx(0.5 * VMAX)  # lifting: V_ff


def test_the_pressure_pi_rule_and_law():
    c = PressurePI()
    c.start(setup())
    assert c.kp_m3_per_pa == pytest.approx(VMAX / 20e5)
    v_a = 1e-3 + 50e-6 + A_A * 0.575
    v_b = 1e-3 + 50e-6 + A_B * (0.63 - 0.575)
    omega = math.sqrt(1.2e9 * (A_A**2 / v_a + A_B**2 / v_b) / 9.5e3)
    assert c.ti_s == pytest.approx(4 * 2 * math.pi / omega, rel=1e-9)
    ff = -VMAX
    # dp 5 bar under the 10 bar set point: P takes back kp e, the integral one step of it
    e = 5e5
    got = c.command_m3(inputs(-1.0, 25e5))[0]  # dp = 25 - 20 = 5 bar
    integral = c.kp_m3_per_pa * 0.005 / c.ti_s * e
    assert got == pytest.approx(ff + c.kp_m3_per_pa * e + integral, rel=1e-12)
    # far below: the whole command taken back, never reversed
    assert c.command_m3(inputs(-1.0, -500e5))[0] == 0.0
    # well above the set point the integral unwinds to zero and V_ff passes
    for _ in range(2000):
        out = c.command_m3(inputs(-1.0, 120e5))[0]
    assert out == ff and c.integral[0] == 0.0


def test_the_slope_governor_backs_off_on_the_extrapolated_dp():
    c = DpSlope()
    c.start(setup())
    assert (c.horizon_s, c.filter_s, c.margin_pa) == (0.05, 0.01, 3e5)
    assert c.command_m3(inputs(-1.0, 40e5))[0] == -VMAX  # dp 20 bar, no slope yet
    # dp falls 10 bar in a sample: slope = (T / (tau_f + T)) x (-10 bar / T)
    slope = 0.005 / 0.015 * (-10e5 / 0.005)
    dp_ext = 10e5 + 0.05 * slope
    back = min(max((3e5 - dp_ext) / 20e5, 0.0), 1.0)
    assert back > 0.0
    assert c.command_m3(inputs(-1.0, 30e5))[0] == pytest.approx(-VMAX * (1 - back), rel=1e-12)


# -- what they do to the cycle (docs/controllers.md's table) ------------------------------------
REALISTIC = sensor_overrides("realistic")


def metrics(scenario: str, controller) -> dict:
    return control_metrics(simulate(scenario, 0.0, REALISTIC, seed=1, controller=controller))


@pytest.fixture(scope="module")
def lower_fast():
    return {
        "baseline": metrics("lower-fast", "baseline"),
        "leak": metrics("lower-fast", CrossPortLeak()),
        "pi": metrics("lower-fast", PressurePI()),
        "slope": metrics("lower-fast", DpSlope()),
    }


def test_on_the_ramp_the_pi_and_the_slope_rule_remove_the_cycle(lower_fast):
    """lower-fast, 0 kg: the baseline hunts (28 switches); the PI on dp and the slope rule
    stay in IV, the PI by giving up speed (tracking 42 %, lag 130 ms), the slope rule with
    5 % and 45 ms; the cross-port leak damps the swing but keeps switching (8)."""
    assert lower_fast["baseline"]["quadrant_switches"] >= 20
    assert lower_fast["pi"]["quadrant_switches"] == 0
    assert lower_fast["pi"]["tracking"] > 0.3 and lower_fast["pi"]["lag_s"] >= 0.1
    assert lower_fast["slope"]["quadrant_switches"] == 0
    assert lower_fast["slope"]["tracking"] < 0.1 and lower_fast["slope"]["lag_s"] <= 0.07
    assert 3 <= lower_fast["leak"]["quadrant_switches"] <= 14
    assert lower_fast["leak"]["p2p_mps"] < 0.7 * lower_fast["baseline"]["p2p_mps"]


def test_on_the_step_feedback_alone_keeps_switching():
    """lower-step, 0 kg: the PI on dp and the slope rule switch 8 and 6 times (dp down to
    -21.3 and -13.0 bar) where the predictive controller stays in IV."""
    pi, slope = metrics("lower-step", PressurePI()), metrics("lower-step", DpSlope())
    assert 4 <= pi["quadrant_switches"] <= 14 and pi["dp_min_bar"] < -10
    assert 2 <= slope["quadrant_switches"] <= 8 and slope["dp_min_bar"] < -5
    assert metrics("lower-step", "predictive")["quadrant_switches"] == 0
