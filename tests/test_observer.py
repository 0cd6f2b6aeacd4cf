"""The predictive observer (Eq. 17-23) against the multibody truth (paper Fig. 6)."""

import dataclasses

import numpy as np
import pytest

from hydraulics.circuit import HydraulicParams
from observer.predictive import (
    ObserverDesignError,
    ObserverParams,
    PredictiveObserver,
    design,
)
from observer.replay import replay
from skidsteer.run.operator import JoystickProfile
from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import Scenario
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import replay_recording, score_arrays

LIGHT_KG = [0.0, 100.0]

# The truth now stands on its tyres; the observer keeps its fixed Table-1 model (frame held).
# Measured on the tyre truth (docs/pump-mode-oscillation.md): lower-fast 0 kg 28 crossings,
# 1 missed (the first), median lead 17 ms, 7 false alarms, RMS error 60.38 bar against the held
# input's 60.35; raise-lower 0 kg alike; 100 kg and raise-lower 50 kg no longer cross;
# raise-lower 600 kg crosses 12 times. These targets were met on the welded frame.
ON_TYRES = pytest.mark.xfail(
    strict=True, reason="observer targets set on the welded frame; not met on the tyre truth"
)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for sc in ("lower-fast", "raise-lower"):
        for p in LIGHT_KG:
            out[sc, p] = simulate(sc, payload_kg=p)
    return out


def _hold_measurements(payload_kg: float, duration_s: float = 2.0):
    hold = Scenario(
        "hold",
        "",
        JoystickProfile.from_points([[0.0, 0.0]]),
        duration_s=duration_s,
        start_fraction=0.5,
    )
    run = simulate(hold, payload_kg=payload_kg)
    b = run.boom
    idx = np.arange(0, len(b["t_s"]), 5)
    y = np.column_stack([b["disp_m3"][idx], b["p_a_pa"][idx], b["p_b_pa"][idx]])
    return run, y, b["disp_cmd_m3"][idx], b["load_force_n"][idx]


@pytest.mark.parametrize("payload", [0.0, 400.0, 840.0])
def test_converges_from_a_wrong_initial_state_within_0p1_s(payload):
    run, y, u, _ = _hold_measurements(payload)
    obs = PredictiveObserver(HydraulicParams())
    obs.reset(y[0])
    obs.x_hat = obs.x_hat + np.array([5e-6, 0.05, 20e5, -10e5])  # far off in every state
    n_future = obs.n - 1
    errors = []
    for k in range(len(y)):
        obs.update(y[k], u[k], np.zeros(n_future))
        errors.append(
            abs(obs.dp_hat_pa - (y[min(k + 1, len(y) - 1), 1] - y[min(k + 1, len(y) - 1), 2]))
        )
    settled = int(round(0.1 / obs.T))
    assert errors[0] > 5e5
    assert max(errors[settled:]) < 0.5e5, f"dp error after 0.1 s: {max(errors[settled:]):.0f} Pa"


@pytest.mark.parametrize("payload", [0.0, 400.0, 840.0])
def test_load_estimate_converges_to_multibody_load_when_holding(payload):
    """DESIGN's gains (Kp 0.5, KI 10 1/s) give a time constant of about 2.5 s; the estimate
    is the force the oil carries."""
    run, y, u, f_l = _hold_measurements(payload, duration_s=8.0)
    obs = PredictiveObserver(HydraulicParams())
    obs.reset(y[0], load_force_n=0.5 * f_l[0])  # start 50 % low
    for k in range(len(y)):
        obs.update(y[k], u[k], np.zeros(obs.n - 1))
    # the oil carries the load less what the creeping seal holds (its friction, negative
    # while sinking: the observer's model has the viscous part only)
    carried = f_l[-1] + run.boom["friction_n"][-1]
    assert obs.load_hat_n == pytest.approx(carried, rel=0.05)


def test_batch_replay_equals_the_streaming_observer(runs):
    run = runs["lower-fast", 0.0]
    o = replay_recording(run.boom, run.observer["t_s"], run.params, run.params.observer)
    np.testing.assert_allclose(o["dp_pred_pa"], run.observer["dp_pred_pa"], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(o["alarm"], run.observer["alarm"])


@pytest.mark.filterwarnings("ignore:Convergence was not reached")
def test_design_refuses_an_unstable_observer():
    params = dataclasses.replace(ObserverParams(), pole_low_hz=1e-9, pole_high_hz=2e-9)
    with pytest.raises(ObserverDesignError, match="spectral radius"):
        design(HydraulicParams(), params, 14.8e3)


def test_observer_poles_near_40_hz():
    d = design(HydraulicParams(), ObserverParams(), 14.8e3)
    f = -np.log(np.abs(d.poles)) / (2 * np.pi * 0.005)
    assert np.all((f > 35.0) & (f < 45.0)), f


@ON_TYRES
@pytest.mark.parametrize("scenario", ["lower-fast", "raise-lower"])
def test_empty_bucket_every_crossing_predicted_with_lead(runs, scenario):
    """On the empty bucket: every crossing predicted, the first of each lowering >= 40 ms
    ahead; inside the relief-capped 6.5 Hz cycle every one >= 15 ms, median >= 28 ms."""
    s = score_arrays(runs[scenario, 0.0].boom, runs[scenario, 0.0].observer)["observer"]
    assert len(s["crossings"]) >= 3
    assert s["missed"] == 0
    assert s["first_lead_s"] and min(s["first_lead_s"]) >= 0.040
    assert s["lead_min_s"] >= 0.015
    assert s["lead_median_s"] >= 0.028


@ON_TYRES
def test_100_kg_lowering_predicted_with_lead(runs):
    s = score_arrays(runs["lower-fast", 100.0].boom, runs["lower-fast", 100.0].observer)
    o = s["observer"]
    assert o["missed"] == 0
    assert min(o["first_lead_s"]) >= 0.040
    assert o["lead_median_s"] >= 0.035
    assert o["lead_min_clear_s"] >= 0.025


@ON_TYRES
@pytest.mark.xfail(
    strict=True,
    reason="with the pump's limits and catalogue leakage the observer raises one false alarm "
    "in a quiet run (lower-fast 150 kg, raise-lower 100 kg), where the truth stays in IV: "
    "a finding, not tuned away",
)
@pytest.mark.parametrize("scenario", ["lower-fast", "raise-lower"])
def test_light_payload_sweep_targets(scenario):
    """0-150 kg (batched runs): every crossing that is not a graze predicted but at most one, the
    first of each lowering >= 40 ms ahead, the median >= 28 ms, every non-graze crossing >= 18 ms.
    A graze (dp through the band and back within the horizon) cannot be alarmed before the crossing
    it follows; those are reported apart and may be missed."""
    from skidsteer.run.batch import sweep

    # raise-lower lowers from its raise at part speed: 100 kg and more stay in quadrant IV;
    # lower-fast at 150 kg stays in IV too (the truth's leakage at catalogue values)
    quiet = {("raise-lower", 100.0), ("raise-lower", 150.0), ("lower-fast", 150.0)}
    for r in sweep(scenario, [0.0, 50.0, 100.0, 150.0]):
        o = r["score"]["observer"]
        if (scenario, r["payload_kg"]) in quiet:
            assert not o["crossings"] and o["false_alarms"] == 0, r["payload_kg"]
            continue
        assert o["crossings"], r["payload_kg"]
        label = f"{scenario} {r['payload_kg']:g} kg"
        assert o["missed"] - o["missed_grazes"] <= 1, label
        assert o["missed_grazes"] <= 1, label
        if o["first_lead_s"]:  # (not when the only crossings are grazes)
            assert min(o["first_lead_s"]) >= 0.040, label
        assert o["lead_median_s"] >= 0.028, label
        assert o["lead_min_clear_s"] >= 0.018, label


@pytest.mark.parametrize(
    "scenario, payload",
    [
        ("lower-fast", 400.0),
        ("lower-fast", 840.0),
        pytest.param("raise-lower", 600.0, marks=ON_TYRES),
        ("lower-slow", 0.0),
    ],
)
def test_no_false_alarm_when_nothing_crosses(scenario, payload):
    run = simulate(scenario, payload_kg=payload)
    s = score_arrays(run.boom, run.observer)
    assert s["true_crossings"] == 0
    assert s["observer"]["false_alarms"] == 0


@ON_TYRES
@pytest.mark.parametrize("payload", LIGHT_KG)
def test_observer_beats_its_held_input_on_error(runs, payload):
    """The known future inputs are what make the prediction: holding the present one over the
    horizon predicts worse."""
    s = score_arrays(runs["lower-fast", payload].boom, runs["lower-fast", payload].observer)
    assert s["observer"]["first_lead_s"]
    assert s["observer"]["rms_error_pa"] < s["rms_baselines"]["held_input"]["rms_error_pa"]


def test_command_noise_hurts_extrapolation_more_than_the_observer():
    """The paper: extrapolating past inputs "is too sensitive to noise"; the delayed
    reference gives the observer the noisy future exactly."""
    run = simulate("lower-fast", overrides={"sensors.command_noise": 0.03}, seed=3)
    s = score_arrays(run.boom, run.observer)
    rms = s["rms_baselines"]
    assert s["observer"]["rms_error_pa"] < rms["ramped_input"]["rms_error_pa"]
    assert s["observer"]["rms_error_pa"] < rms["held_input"]["rms_error_pa"]


def test_replay_function_shapes():
    t = np.arange(20) * 0.005
    y = np.column_stack([np.zeros(20), np.full(20, 40e5), np.full(20, 22e5)])
    out = replay(HydraulicParams(), ObserverParams(), t, y, np.zeros(20))
    assert set(out) >= {"t_s", "dp_hat_pa", "dp_pred_pa", "load_force_hat_n", "alarm"}
    assert all(len(v) == 20 for v in out.values())


def test_run_params_carry_the_observer_group():
    names = {r.name for r in RunParams().rows()}
    assert "observer.horizon_steps" in names and "observer.alarm_margin_pa" in names
