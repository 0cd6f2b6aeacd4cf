"""A run's observer and practitioners' alarms scored against the truth dp: the lead of each
alarm at the true crossings (:mod:`observer.scoring`) and the prediction errors."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from observer import alarms, scoring
from observer.predictive import ObserverParams
from observer.replay import replay
from skidsteer import signals
from skidsteer.run.params import RunParams

PREDICTORS = signals.predictors()  # recorded predictions with their alarm: the observer's
#: The alarms a practitioner would write, scored beside the observer's (observer.alarms).
PRACTITIONER = ("dp_threshold", "dp_slope", "paper_observer")
#: The observer's prediction with other futures: RMS errors only (they share its alarm).
RMS_BASELINES = {
    "held_input": "dp_pred_held_input_pa",
    "ramped_input": "dp_pred_ramped_input_pa",
}


def _measured(boom: dict[str, np.ndarray], obs: dict[str, np.ndarray], key: str) -> np.ndarray:
    """A measured column of the observer channel; for recordings made before it was recorded,
    the truth at the control samples (ideal sensors)."""
    if f"{key}_meas_pa" in obs:
        return np.asarray(obs[f"{key}_meas_pa"], dtype=float)
    idx = np.searchsorted(boom["t_s"], obs["t_s"])
    return np.asarray(boom[f"{key}_pa"], dtype=float)[idx]


def paper_form(params: RunParams) -> ObserverParams:
    """The paper's form of the observer: its horizon (practitioner.paper_horizon_steps),
    margin 0 and the plain alarm (no hold, no hysteresis, no noise term; armed beyond
    observer.alarm_arm_pa like every alarm here), and Eq. 23 without anti-windup."""
    return dataclasses.replace(
        params.observer,
        horizon_steps=params.practitioner.paper_horizon_steps,
        alarm_margin_pa=0.0,
        alarm_release_pa=0.0,
        alarm_hold_s=0.0,
        alarm_noise_z=0.0,
        anti_windup=False,
    )


def debounce_settings(op: ObserverParams) -> dict[str, float]:
    """The debouncing every alarm here shares with the observer's (arming, hysteresis, hold,
    sample time): keyword arguments of :func:`observer.alarms.debounced_alarm`."""
    return {
        "arm_pa": op.alarm_arm_pa,
        "release_pa": op.alarm_release_pa,
        "hold_s": op.alarm_hold_s,
        "sample_time_s": op.sample_time_s,
    }


def practitioner_alarms(
    boom: dict[str, np.ndarray], obs: dict[str, np.ndarray], params: RunParams
) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Each practitioner alarm's (prediction, alarm, horizon) on the measured signals."""
    op, pp = params.observer, params.practitioner
    T = op.sample_time_s
    dp = _measured(boom, obs, "dp")
    debounce = debounce_settings(op)
    out: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
    out["dp_threshold"] = (dp, alarms.threshold_alarm(dp, pp.threshold_pa, **debounce), 0.0)
    slope = alarms.slope_prediction(dp, pp.slope_horizon_s, pp.slope_filter_s, T)
    out["dp_slope"] = (
        slope,
        alarms.debounced_alarm(dp, slope, margin_pa=pp.slope_margin_pa, **debounce),
        pp.slope_horizon_s,
    )
    paper = paper_form(params)
    y = np.column_stack(
        [
            obs["disp_meas_m3"] if "disp_meas_m3" in obs else _truth_at(boom, obs, "disp_m3"),
            _measured(boom, obs, "p_a"),
            _measured(boom, obs, "p_b"),
        ]
    )
    u = obs["disp_applied_m3"] if "disp_applied_m3" in obs else _truth_at(boom, obs, "disp_cmd_m3")
    o = replay(params.hydraulics, paper, obs["t_s"], y, u)
    out["paper_observer"] = (o["dp_pred_pa"], o["alarm"], paper.horizon_s)
    return out


def _truth_at(boom: dict[str, np.ndarray], obs: dict[str, np.ndarray], key: str) -> np.ndarray:
    return np.asarray(boom[key], dtype=float)[np.searchsorted(boom["t_s"], obs["t_s"])]


def score_arrays(
    boom: dict[str, np.ndarray],
    obs: dict[str, np.ndarray],
    *,
    params: RunParams | None = None,
    hysteresis_pa: float = scoring.DEFAULT_HYSTERESIS_PA,
    window_s: float | None = scoring.DEFAULT_WINDOW_S,
    dropout_s: float = scoring.DEFAULT_DROPOUT_S,
) -> dict[str, Any]:
    """The observer's alarm and the practitioner's alarms against the truth dp (one set of
    true crossings; leads as :mod:`observer.alarms` defines them), and the RMS errors of the
    observer's prediction with other futures. ``params``: the run's (default: defaults)."""
    params = params or RunParams()
    horizon = float(obs["horizon_s"][0])
    crossings = scoring.true_crossings(boom["t_s"], boom["dp_pa"], hysteresis_pa)
    from skidsteer.run.sensors import preset_name

    out: dict[str, Any] = {
        "sensors": preset_name(params.sensors),
        "horizon_s": horizon,
        "hysteresis_pa": hysteresis_pa,
        "window_s": window_s,
        "dropout_s": dropout_s,
        "duration_s": float(boom["t_s"][-1] - boom["t_s"][0]),
        "true_crossings": len(crossings),
    }

    def one(pred: np.ndarray, alarm: np.ndarray, h: float) -> dict[str, Any]:
        result = scoring.score(
            boom["t_s"],
            boom["dp_pa"],
            obs["t_s"],
            pred,
            alarm,
            h,
            hysteresis_pa=hysteresis_pa,
            window_s=window_s,
            dropout_s=dropout_s,
            crossings=crossings,
            graze_s=horizon,
        )
        if h == 0.0:  # an alarm on the present dp predicts nothing: no prediction error
            result["rms_error_pa"] = result["max_error_pa"] = None
        return result

    out["observer"] = one(obs["dp_pred_pa"], obs["alarm"], horizon)
    out["practitioner"] = {
        name: one(pred, alarm, h)
        for name, (pred, alarm, h) in practitioner_alarms(boom, obs, params).items()
    }
    rms = {}
    for name, key in RMS_BASELINES.items():
        if key in obs and not np.all(np.isnan(obs[key])):  # a recording may carry none
            r, m = scoring.prediction_errors(
                boom["t_s"], boom["dp_pa"], obs["t_s"], obs[key], horizon
            )
            rms[name] = {"rms_error_pa": r, "max_error_pa": m}
    out["rms_baselines"] = rms
    return out
