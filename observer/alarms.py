"""Pump-mode alarms on measured signals: the observer's debounced, noise-aware alarm, and the
alarms a practitioner would write without an observer.

Every alarm here is a causal filter over the control samples (period T): it sees the measured
dp = p_A - p_B at sample k and a prediction of dp one horizon ahead, and nothing later.

**The debounced alarm** (:func:`debounced_alarm`). With s the prediction's signed distance to
the crossing (s = +dp_pred while the measured dp > 0, -dp_pred while it is < 0):

- it is armed only while |dp_meas| >= ``arm_pa`` (just after a crossing the prediction still
  carries the old side, and that is no forecast of the next one);
- an episode starts when, armed, s < ``margin_pa - z sigma``: the prediction comes within the
  margin of crossing by more than ``z`` of its own noise standard deviation ``sigma``;
- it lasts at least ``hold_s``, and ends when the measured dp has changed side (the crossing
  happened: armed on the other side) or, armed, s rises above the onset level plus
  ``release_pa`` (hysteresis); after a crossing the flag is down for one sample at least, so
  that every episode has an onset.

So one approach to a crossing gives one episode, and sensor noise alone must push the
prediction ``z`` sigma past the margin to raise one. With ideal sensors (sigma = 0) the onset
is the plain alarm's (:func:`observer.predictive.alarm`).

**The prediction's noise** (:func:`prediction_sigma_pa`): the standard deviation of the
observer's dp(k+n) under white measurement noise of the given covariance, propagated through
the observer's own model (Eq. 19-23: its impulse response from each measured channel to the
prediction, squared and summed). The seal's Coulomb term is left out (its slope is zero away
from standstill), so this is the linear observer's figure.

**Practitioner alarms**, on the measured dp alone: a threshold (:func:`threshold_alarm`: dp
within a level of zero) and the slope extrapolation dp + h d(dp)/dt with a first-order filtered
derivative (:func:`slope_prediction`), both through the same debouncing (sigma = 0).

**Lead**, as every table and test here counts it, is defined once in :mod:`observer.scoring`:
an episode (drop-outs under 20 ms bridged) counts for a crossing only if it is on at the
crossing, from its onset anywhere in the approach; an alarm chattering off for longer starts
a new episode and so costs lead; the debounced alarm does not chatter.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydraulics.parameters import Parameters, param, whole
from observer.predictive import observer_predict, observer_step


@dataclass(frozen=True)
class PractitionerParams(Parameters):
    """The alarms an engineer would write without an observer, as scored beside it."""

    threshold_pa: float = param(
        10.0e5,
        "Pa",
        "assumed, typical: alarm when the measured dp is within this of zero (above the "
        "empty bucket's slow-lowering dp of 5-14 bar it would alarm all the time)",
        ge=0.0,
        le=100e5,
    )
    slope_margin_pa: float = param(
        3.0e5,
        "Pa",
        "assumed, typical: alarm when dp + h d(dp)/dt falls within this of zero (the "
        "observer's own margin)",
        ge=0.0,
        le=100e5,
    )
    slope_horizon_s: float = param(
        0.05, "s", "the observer's horizon (n T = 50 ms): the same look-ahead", gt=0.0, le=1.0
    )
    slope_filter_s: float = param(
        0.01,
        "s",
        "assumed, typical: time constant of the derivative's low-pass (two samples)",
        ge=0.0,
        le=1.0,
    )
    paper_horizon_steps: int = whole(
        6, "samples", "paper: n = 6 (30 ms), alarm margin 0", ge=1, le=100
    )


def _alarm_loop(dp_meas, pred, sigma_pos, sigma_neg, margin, arm, release, hold_n, z, out):
    """The debounced alarm over a whole sequence (see the module docstring); ``out`` bool."""
    on = False
    side = 0.0
    held = 0
    for k in range(dp_meas.shape[0]):
        m = dp_meas[k]
        armed = abs(m) >= arm
        sign = 1.0 if m >= 0.0 else -1.0
        sigma = sigma_pos if m >= 0.0 else sigma_neg
        level = margin - z * sigma
        s = sign * pred[k]
        crossed = False
        if on:
            held += 1
            if armed and sign != side:
                on = False  # the measured dp changed side: the crossing came
                crossed = True
            elif armed and held >= hold_n and s >= level + release:
                on = False
        # After a crossing the flag drops for a sample, so that the next episode has an onset.
        if not on and not crossed and armed and s < level:
            on = True
            side = sign
            held = 0
        out[k] = on


try:
    from numba import njit

    _alarm_compiled = njit(cache=True, nogil=True)(_alarm_loop)
except Exception:  # numba absent or no cache directory: the same loop in Python
    _alarm_compiled = _alarm_loop


def debounced_alarm(
    dp_meas_pa: np.ndarray,
    dp_pred_pa: np.ndarray,
    *,
    margin_pa: float,
    arm_pa: float,
    release_pa: float,
    hold_s: float,
    sample_time_s: float,
    z: float = 0.0,
    sigma_pa: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """The debounced, noise-aware alarm of each sample (bool array); ``sigma_pa`` is the
    prediction's noise standard deviation while dp >= 0 and while dp < 0."""
    m = np.ascontiguousarray(dp_meas_pa, dtype=np.float64)
    p = np.ascontiguousarray(dp_pred_pa, dtype=np.float64)
    if m.shape != p.shape or m.ndim != 1:
        raise ValueError(f"dp_meas {m.shape} and dp_pred {p.shape} must be equal 1-D shapes")
    out = np.zeros(m.shape, dtype=np.bool_)
    hold_n = int(math.floor(hold_s / sample_time_s + 0.5))
    _alarm_compiled(
        m,
        p,
        float(sigma_pa[0]),
        float(sigma_pa[1]),
        float(margin_pa),
        float(arm_pa),
        float(release_pa),
        hold_n,
        float(z),
        out,
    )
    return out


def prediction_sigma_pa(
    coefficients: Any, gains: tuple, n_future: int, noise_std: tuple[float, float, float]
) -> float:
    """Standard deviation of the observer's predicted dp(k+n) under white measurement noise
    of standard deviations ``noise_std`` = (V [m^3/rev], p_A [Pa], p_B [Pa]), independent.

    The observer's kernels are run from rest on a unit impulse in each channel (the Coulomb
    term off: the observer is then linear), and the squared responses summed until they have
    died away. ``coefficients`` and ``gains`` are the design's (``design_coefficients``,
    ``observer_gains``). Cached: a design and a sensor set
    give one figure, and its impulse responses cost some 80 ms in Python."""
    return _prediction_sigma_pa(
        tuple(float(v) for v in coefficients),
        tuple(gains),
        int(n_future),
        tuple(float(v) for v in noise_std),
    )


@functools.lru_cache(maxsize=64)
def _prediction_sigma_pa(
    coefficients: tuple, gains: tuple, n_future: int, noise_std: tuple[float, float, float]
) -> float:
    """The impulse-response sum of :func:`prediction_sigma_pa` (hashable arguments)."""
    # the linear observer: no Coulomb term, no anti-windup limits
    g = tuple(gains[:7]) + (False, -math.inf, math.inf, -math.inf, math.inf, math.inf)
    future = [0.0] * n_future
    total = 0.0
    for channel, std in enumerate(noise_std):
        if std == 0.0:
            continue
        x0 = x1 = x2 = x3 = integral = 0.0
        acc = 0.0
        for k in range(20000):
            y = [0.0, 0.0, 0.0]
            if k == 0:
                y[channel] = 1.0
            x0, x1, x2, x3, integral, load = observer_step(
                x0, x1, x2, x3, integral, y[0], y[1], y[2], 0.0, coefficients, g, math.nan
            )
            h = observer_predict(x0, x1, x2, x3, future, load, coefficients)
            acc += h * h
            if k > 50 and h * h < 1e-14 * acc:
                break
        total += acc * std * std
    return math.sqrt(total)


def threshold_alarm(
    dp_meas_pa: np.ndarray,
    level_pa: float,
    *,
    arm_pa: float,
    release_pa: float,
    hold_s: float,
    sample_time_s: float,
) -> np.ndarray:
    """A practitioner's first alarm: the measured dp is within ``level_pa`` of zero (the
    prediction is dp itself), debounced like the observer's."""
    m = np.asarray(dp_meas_pa, dtype=float)
    return debounced_alarm(
        m,
        m,
        margin_pa=level_pa,
        arm_pa=arm_pa,
        release_pa=release_pa,
        hold_s=hold_s,
        sample_time_s=sample_time_s,
    )


def slope_prediction(
    dp_meas_pa: np.ndarray, horizon_s: float, filter_s: float, sample_time_s: float
) -> np.ndarray:
    """dp + h d(dp)/dt, the derivative a backward difference through a first-order low-pass
    of time constant ``filter_s`` (discretised exactly at the sample time): what a controls
    engineer writes to see a crossing coming without a model."""
    m = np.asarray(dp_meas_pa, dtype=float)
    out = np.empty_like(m)
    a = math.exp(-sample_time_s / filter_s) if filter_s > 0.0 else 0.0
    d = 0.0
    prev = float(m[0]) if m.size else 0.0
    for k, v in enumerate(m.tolist()):
        d = a * d + (1.0 - a) * (v - prev) / sample_time_s
        prev = v
        out[k] = v + horizon_s * d
    return out


def measurement_noise_std(
    pressure_noise_pa: float, displacement_noise_m3: float, pressure_quantum_pa: float = 0.0
) -> tuple[float, float, float]:
    """(V, p_A, p_B) noise standard deviations of sensors with white noise and a rounding
    quantum q (uniform rounding error: variance q^2 / 12)."""
    p = math.sqrt(pressure_noise_pa**2 + pressure_quantum_pa**2 / 12.0)
    return (float(displacement_noise_m3), p, p)


def observer_prediction_sigma_pa(
    observer: Any, noise_std: tuple[float, float, float]
) -> tuple[float, float]:
    """:func:`prediction_sigma_pa` of a :class:`~observer.predictive.PredictiveObserver`'s
    nominal design on each side (dp >= 0, dp < 0; the middle of a scheduled bank)."""
    out = []
    for bank in observer._coefs:
        k = bank[len(bank) // 2]
        out.append(prediction_sigma_pa(k, observer._gains, observer.n - 1, noise_std))
    if len(out) == 1:
        out.append(out[0])
    return out[0], out[1]


def observer_alarm(
    params: Any,
    dp_meas_pa: np.ndarray,
    dp_pred_pa: np.ndarray,
    sigma_pa: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """The observer's alarm with the settings of ``params`` (an ``ObserverParams``)."""
    return debounced_alarm(
        dp_meas_pa,
        dp_pred_pa,
        margin_pa=params.alarm_margin_pa,
        arm_pa=params.alarm_arm_pa,
        release_pa=params.alarm_release_pa,
        hold_s=params.alarm_hold_s,
        sample_time_s=params.sample_time_s,
        z=params.alarm_noise_z,
        sigma_pa=sigma_pa,
    )
