"""What operators do (the operator scenarios of skidsteer.run.scenarios) and an observer that
does not wind up on them: the load estimator's anti-windup (observer.predictive) on the top
end stop, its kernel rules, and that it changes nothing where no stop is reached."""

import math

import numpy as np
import pytest

from hydraulics.circuit import HydraulicParams
from observer.predictive import (
    COEF_L,
    ObserverParams,
    load_range_n,
    make_observer_kernels,
    observer_gains,
)
from skidsteer.run.scenarios import OPERATOR_SCENARIOS, builtin
from skidsteer.run.scoring import score_arrays
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate

REALISTIC = sensor_overrides("realistic")


def COMBINED_TRUTH(figures: str) -> pytest.MarkDecorator:  # noqa: N802 (a marker, as ON_TYRES)
    """A target set before the frame stood on its tyres and the pump had its limits, missed on
    that truth: strict, so a change back is noticed."""
    return pytest.mark.xfail(strict=True, reason=f"on the tyres with the pump's limits: {figures}")


LIGHT_KG, HEAVY_KG = 0.0, 160.0


def test_load_range_is_what_the_circuit_can_hold():
    h = HydraulicParams()
    lo, hi = load_range_n(h, ObserverParams())
    a_p, alpha = h.cylinder.piston_area_m2, h.cylinder.area_ratio
    assert lo == 0.0
    assert hi == pytest.approx(a_p * h.relief.setting_pa - alpha * a_p * h.charge.relief_setting_pa)
    g = observer_gains(h, ObserverParams())
    assert g[8] == pytest.approx(ObserverParams().end_stop_margin_m)
    assert g[9] == pytest.approx(h.cylinder.stroke_m - ObserverParams().end_stop_margin_m)
    # the relief's opening: its setting over charge pressure, less five roundings of its corner
    rv = h.relief
    assert g[12] == pytest.approx(rv.setting_pa + h.charge.relief_setting_pa - 5 * rv.smoothing_pa)
    off = observer_gains(h, ObserverParams(anti_windup=False))
    assert off[8:] == (-math.inf, math.inf, -math.inf, math.inf, math.inf)


def _kernel_case():
    """The step with no model but one entry: x_hat's velocity (row 1) is L[1, 0] y0 = y0, so
    the test sets the estimated velocity through y0."""
    step, *_ = make_observer_kernels(math.tanh)
    k = [0.0] * 64
    k[COEF_L + 3] = 1.0
    kp, ki, T = 0.5, 10.0, 0.005
    a_p, alpha = 6.3e-3, 0.64
    x_lo, x_hi, f_lo, f_hi, p_open = 0.003, 0.627, 0.0, 120e3, 227e5
    g = (a_p, -alpha * a_p, kp, ki, T, 0.0, 1e-3, False, x_lo, x_hi, f_lo, f_hi, p_open)
    return step, k, g


def test_kernel_holds_the_integral_on_an_end_stop():
    step, k, g = _kernel_case()
    a_p, cd2, kp, ki, T = g[:5]
    e_a, e_b = 30e5, 1e5  # a pressure error the model cannot explain: the stop's reaction
    f_err = a_p * e_a + cd2 * e_b
    integral = 2.0e6  # some history
    mid = 0.5 * (g[8] + g[9])
    *_, i_free, f_free = step(0.0, 0.0, 0.0, 0.0, integral, 0.0, e_a, e_b, 0.0, k, g, mid)
    assert i_free == pytest.approx(integral + f_err, rel=1e-12)
    assert f_free == pytest.approx(kp * f_err + ki * T * (integral + f_err - f_err / 2), rel=1e-12)
    for x_m in (g[9], g[9] + 0.002, g[8], 0.0):
        *_, i_stop, f_stop = step(0.0, 0.0, 0.0, 0.0, integral, 0.0, e_a, e_b, 0.0, k, g, x_m)
        assert i_stop == integral
        assert f_stop == pytest.approx(ki * T * integral, rel=1e-12)
    # no position measured (NaN): the paper's step
    *_, i_nan, f_nan = step(0.0, 0.0, 0.0, 0.0, integral, 0.0, e_a, e_b, 0.0, k, g, math.nan)
    assert (i_nan, f_nan) == (i_free, f_free)


def test_kernel_holds_the_integral_while_a_relief_passes_oil():
    """A measured line pressure at the relief's opening (either line) holds the integral as
    an end stop does: the relief's flow is a force the model cannot explain."""
    step, k, g = _kernel_case()
    a_p, cd2, kp, ki, T = g[:5]
    p_open, mid, integral = g[12], 0.5 * (g[8] + g[9]), 2.0e6
    for y1, y2 in ((p_open, 22e5), (p_open + 5e5, 22e5), (22e5, p_open)):
        *_, i_r, f_r = step(0.0, 0.0, 0.0, 0.0, integral, 0.0, y1, y2, 0.0, k, g, mid)
        assert i_r == integral
        assert f_r == pytest.approx(ki * T * integral, rel=1e-12)
    below = p_open - 1e5  # just under the opening, from no history: the paper's step
    *_, i_b, f_b = step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, below, 22e5, 0.0, k, g, mid)
    f_err = a_p * below + cd2 * 22e5
    assert i_b == pytest.approx(f_err, rel=1e-12)
    assert f_b == pytest.approx(kp * f_err + ki * T * f_err / 2, rel=1e-12)


def test_kernel_stops_the_estimated_velocity_into_a_stop_only():
    step, k, g = _kernel_case()
    top, bottom, mid = g[9] + 0.001, g[8] - 0.001, 0.5 * (g[8] + g[9])
    for x_m, v, expected in (
        (top, 0.2, 0.0),  # into the top stop: held at rest
        (top, -0.2, -0.2),  # leaving it downwards: free
        (bottom, -0.2, 0.0),
        (bottom, 0.2, 0.2),
        (mid, 0.2, 0.2),
        (mid, -0.2, -0.2),
    ):
        _, n1, *_ = step(0.0, 0.0, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, k, g, x_m)
        assert n1 == expected, (x_m, v)


def test_kernel_clamps_the_estimate_to_the_load_range():
    step, k, g = _kernel_case()
    a_p, cd2, kp, ki, T = g[:5]
    f_lo, f_hi = g[10], g[11]
    mid = 0.5 * (g[8] + g[9])
    integral = 0.99 * f_hi / (ki * T)  # the estimate just under the top of the range
    e_a = 0.2 * f_hi / a_p  # an error that would carry it past
    *_, i_new, f_new = step(0.0, 0.0, 0.0, 0.0, integral, 0.0, e_a, 0.0, 0.0, k, g, mid)
    assert kp * a_p * e_a + ki * T * (integral + a_p * e_a / 2) > f_hi
    assert f_new == f_hi and i_new == integral
    *_, i_new, f_new = step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1e5, 0.0, 0.0, k, g, mid)
    assert f_new == f_lo and i_new == 0.0


@pytest.fixture(scope="module")
def top_stop_runs():
    out = {}
    for aw in (False, True):
        for p in (LIGHT_KG, HEAVY_KG):
            for ctrl in ("baseline", "predictive"):
                # the controller's end cushion off: the machine held on the stop, as the
                # observer's anti-windup is tested
                ov = {**REALISTIC, "observer.anti_windup": float(aw), "predictive.cushion_mps2": 0}
                out[aw, p, ctrl] = simulate(
                    "top-stop-lower", p, overrides=ov, seed=1, controller=ctrl
                )
    return out


def _on_the_stop(run):
    """Observer samples, F_hat, the static load F_L there, and which samples are on the top
    stop by the true position (within 1 mm of the full stroke)."""
    b, o = run.boom, run.observer
    t = o["t_s"]
    idx = np.searchsorted(b["t_s"], t)
    stroke = run.params.hydraulics.cylinder.stroke_m
    on = b["x_m"][idx] >= stroke - 1e-3
    return t, o["load_force_hat_n"], b["load_force_n"][idx], on


@pytest.mark.parametrize("payload", [LIGHT_KG, HEAVY_KG])
@pytest.mark.parametrize("controller", ["baseline", "predictive"])
def test_load_estimate_does_not_wind_up_on_the_end_stop(top_stop_runs, payload, controller):
    """On the stop F_hat stays within the machine's load range, held at the value it had on
    arrival (the paper's Eq. 23 winds it to several times the static load); within 0.2 s of
    leaving the stop it is within 10 % of the static load again."""
    run = top_stop_runs[True, payload, controller]
    t, f_hat, f_l, on = _on_the_stop(run)
    assert on.sum() * run.params.observer.sample_time_s > 0.4  # half a second on the stop
    lo, hi = load_range_n(run.params.hydraulics, run.params.observer)
    assert np.all((f_hat[on] >= lo) & (f_hat[on] <= hi))
    assert np.ptp(f_hat[on]) == 0.0  # not integrating the stop's reaction
    leave = t[on][-1]
    after = (t > leave) & (t <= leave + 0.2)
    assert np.min(np.abs(f_hat[after] - f_l[after]) / f_l[after]) <= 0.10
    # the paper's form on the same run winds up: the test can tell the two apart
    t0, f0, fl0, on0 = _on_the_stop(top_stop_runs[False, payload, controller])
    assert np.max(f0[on0] / fl0[on0]) > 2.0


@pytest.mark.xfail(
    strict=True,
    reason="on the combined truth (tyres, the pump's limits) the anti-windup no longer halves "
    "the switches after the stop: 6 against 4 without it at one payload",
)
def test_predictive_controller_after_the_end_stop_no_longer_hunts(top_stop_runs):
    """The wound-up estimate made the predictive controller hunt on the lowering after the
    stop; with the anti-windup it switches half as often or less (measured: 2 at 0 kg, 4 at
    160 kg against 16 and 8) and dp stays far above the -100 bar of the wound-up runs."""
    for p in (LIGHT_KG, HEAVY_KG):
        wound = top_stop_runs[False, p, "predictive"]
        fixed = top_stop_runs[True, p, "predictive"]
        assert fixed.quadrant_switches() <= wound.quadrant_switches() / 2
        assert fixed.boom["dp_pa"].min() > 0.5 * wound.boom["dp_pa"].min()


def test_anti_windup_changes_nothing_where_no_stop_is_reached():
    """lower-fast with 400 kg never reaches a stop and its estimate stays inside the load
    range: the recording's signals are the same bits with the anti-windup on and off."""
    on = simulate("lower-fast", 400.0)
    off = simulate("lower-fast", 400.0, overrides={"observer.anti_windup": 0.0})
    stroke = on.params.hydraulics.cylinder.stroke_m
    margin = on.params.observer.end_stop_margin_m
    x = on.observer["x_meas_m"]
    lo, hi = load_range_n(on.params.hydraulics, on.params.observer)
    f = off.observer["load_force_hat_n"]
    assert np.all((x > margin) & (x < stroke - margin)) and np.all((f > lo) & (f < hi))
    for channel in ("boom", "observer"):
        a, b = getattr(on, channel), getattr(off, channel)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{channel}.{key}")


@pytest.mark.parametrize("name", OPERATOR_SCENARIOS)
def test_operator_scenarios_do_what_they_say(name):
    """Each operator scenario's joystick: a full lowering at least (the wave rocks between
    20 % and full), from a pose the lowering stays clear of the bottom stop."""
    sc = builtin(name)
    u = np.asarray(sc.joystick.commands)
    assert u.min() <= -0.99  # the wave's breakpoints sample its sine
    t = np.linspace(0.0, sc.duration_s, 2001)
    h = HydraulicParams()
    v_full = h.pump.speed_rev_s * h.pump.displacement_max_m3 / h.cylinder.piston_area_m2
    travel = -np.sum(np.minimum(sc.joystick(t), 0.0)) * (t[1] - t[0]) * v_full
    start = sc.start_fraction * h.cylinder.stroke_m
    assert travel < start


@pytest.fixture(scope="module")
def operator_runs():
    out = {}
    for name in OPERATOR_SCENARIOS:
        for p in (LIGHT_KG, HEAVY_KG):
            for ctrl in ("baseline", "predictive"):
                run = simulate(name, p, overrides=REALISTIC, seed=1, controller=ctrl)
                out[name, p, ctrl] = (run, score_arrays(run.boom, run.observer, params=run.params))
    return out


@pytest.mark.parametrize("payload", [LIGHT_KG, HEAVY_KG])
@pytest.mark.parametrize("name", OPERATOR_SCENARIOS)
def test_baseline_first_crossings_predicted_40_ms_ahead(operator_runs, name, payload, request):
    """With the baseline controller every operator scenario's lowering crosses (the pump
    hunts), and the first crossing of each lowering is predicted >= 40 ms ahead, scored
    strictly (observer.scoring), with realistic sensors."""
    if (name, payload) == ("lower-stop-restart", HEAVY_KG):
        request.applymarker(
            COMBINED_TRUTH(
                "the restart's first crossing is missed (the first lowering's is 120 ms ahead)"
            )
        )
    run, s = operator_runs[name, payload, "baseline"]
    first = [c for c in s["observer"]["crossings"] if c["first"] and not c["graze"]]
    assert first, "no lowering crossed"
    assert all(c["lead_s"] is not None and c["lead_s"] >= 0.040 for c in first), first


@pytest.mark.parametrize("payload", [LIGHT_KG, HEAVY_KG])
@pytest.mark.parametrize("name", OPERATOR_SCENARIOS)
def test_predictive_controller_keeps_most_of_the_hunting_away(
    operator_runs, name, payload, request
):
    """Against the baseline on the same scenario: at most a quarter of its switches and at
    most a quarter of its dip below zero. (The targets of at most one switch and dp above
    -5 bar hold only at 0 kg on the step, the wave and the restart: docs/control.md.)"""
    if (name, payload) == ("lower-wave", HEAVY_KG):
        request.applymarker(COMBINED_TRUTH("dp dips to -22.7 bar against the baseline's -65.2"))
    base, _ = operator_runs[name, payload, "baseline"]
    pred, _ = operator_runs[name, payload, "predictive"]
    assert pred.quadrant_switches() <= base.quadrant_switches() / 4
    assert pred.boom["dp_pa"].min() >= base.boom["dp_pa"].min() / 4


@pytest.mark.parametrize("name", ["lower-step", "lower-wave", "lower-stop-restart"])
def test_predictive_controller_stays_in_quadrant_iv_on_light_lowerings(operator_runs, name):
    pred, _ = operator_runs[name, LIGHT_KG, "predictive"]
    charge = pred.params.hydraulics.charge.relief_setting_pa
    assert pred.quadrant_switches() == 0
    assert pred.boom["dp_pa"].min() > 0.0
    # no chamber below charge pressure (less the make-up check valve's cracking)
    low = np.minimum(pred.boom["p_a_pa"], pred.boom["p_b_pa"])
    assert low.min() >= charge - pred.params.hydraulics.pocv.cracking_pa


PITCH_SHAPED = {**REALISTIC, "predictive.pitch_shaper_s": 0.265}


@pytest.fixture(scope="module")
def pitch_shaped_runs():
    return {
        (name, p): simulate(name, p, overrides=PITCH_SHAPED, seed=1, controller="predictive")
        for name in OPERATOR_SCENARIOS
        for p in (LIGHT_KG, HEAVY_KG)
    }


@pytest.mark.parametrize("payload", [LIGHT_KG, HEAVY_KG])
@pytest.mark.parametrize("name", OPERATOR_SCENARIOS)
def test_the_pitch_shaped_plan_keeps_steps_and_reversals_in_quadrant_iv(
    pitch_shaped_runs, name, payload, request
):
    """With the frame's pitch mode shaped out of the plan (predictive.pitch_shaper_s = T_p / 2
    at 160 kg), every operator scenario but the end stop's, at 0 and 160 kg with realistic
    sensors: at most one III/IV switch, dp above -5 bar, no chamber below charge pressure
    (less the make-up valve's cracking). Measured: no switch, dp at least +1.6 bar."""
    if name == "top-stop-lower":
        request.applymarker(
            pytest.mark.xfail(
                strict=True,
                reason="the boom reaches the stop (the cushion's 3 mm margin overrun by the "
                "pump's lag and the shaper's) and the load passes to the stop and back: seed 1, "
                "1 and 2 switches, dp down to -7.6 and -16.1 bar",
            )
        )
    run = pitch_shaped_runs[name, payload]
    h = run.params.hydraulics
    assert run.quadrant_switches() <= 1
    assert run.boom["dp_pa"].min() >= -5e5, run.boom["dp_pa"].min() / 1e5
    low = np.minimum(run.boom["p_a_pa"], run.boom["p_b_pa"])
    assert low.min() >= h.charge.relief_setting_pa - h.pocv.cracking_pa
