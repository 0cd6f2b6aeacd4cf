"""Scoring predictions of the pump-mode switch against the multibody truth (arrays only).

A true crossing is a sign change of the truth dp = p_A - p_B through a hysteresis band: the
dp must leave the band on the other side (|dp| > ``hysteresis_pa``) for the change to count,
and the crossing time is the last zero passage before it left (linear interpolation). An alarm
episode starts at the first observer sample whose prediction of dp(k+n) has the opposite sign
of the measured dp (within the alarm margin; see :func:`observer.predictive.alarm`). A crossing
is predicted when an alarm episode started in the ``window_s`` before it (and after the
previous crossing); its lead is t_crossing - t_alarm. Alarm episodes matched to no crossing are
false alarms; crossings with no alarm are missed.

A crossing that comes less than ``graze_s`` (default: the horizon) after the previous one is a
*graze*: dp dipped through the band and straight back. Its alarm would have to be raised
before the previous crossing had happened, i.e. while the measured dp was still on the side it
is about to return to, which an alarm "prediction opposite to the present sign" cannot do; so
grazes are counted and reported apart (``grazes``, ``missed_grazes``, ``lead_min_clear_s``),
not hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_HYSTERESIS_PA = 2.0e5
DEFAULT_WINDOW_S = 0.15
#: A crossing is the first of a lowering when the previous one is this long ago (or none).
FIRST_CROSSING_GAP_S = 0.5


@dataclass(frozen=True)
class Crossing:
    t_s: float
    direction: int  # -1: dp falls through zero (IV -> III), +1: rises (III -> IV)
    first: bool


def true_crossings(
    t_s: np.ndarray, dp_pa: np.ndarray, hysteresis_pa: float = DEFAULT_HYSTERESIS_PA
) -> list[Crossing]:
    """Sign changes of ``dp_pa`` that go through the band [-h, +h] (Schmitt trigger)."""
    t = np.asarray(t_s, dtype=float)
    dp = np.asarray(dp_pa, dtype=float)
    out: list[Crossing] = []
    state = 0
    last_zero = np.nan
    for i in range(len(dp)):
        if i > 0 and (dp[i - 1] > 0.0) != (dp[i] > 0.0):
            a, b = dp[i - 1], dp[i]
            last_zero = t[i - 1] + (t[i] - t[i - 1]) * a / (a - b) if a != b else t[i]
        if dp[i] > hysteresis_pa:
            new = 1
        elif dp[i] < -hysteresis_pa:
            new = -1
        else:
            continue
        if state != 0 and new != state and np.isfinite(last_zero):
            first = not out or last_zero - out[-1].t_s > FIRST_CROSSING_GAP_S
            out.append(Crossing(float(last_zero), new, first))
        state = new
    return out


def alarm_onsets(t_s: np.ndarray, alarm: np.ndarray) -> np.ndarray:
    a = np.asarray(alarm, dtype=bool)
    starts = a & ~np.concatenate([[False], a[:-1]])
    return np.asarray(t_s, dtype=float)[starts]


def prediction_errors(
    truth_t_s: np.ndarray,
    truth_dp_pa: np.ndarray,
    obs_t_s: np.ndarray,
    pred_dp_pa: np.ndarray,
    horizon_s: float,
) -> tuple[float, float]:
    """RMS and max |dp_pred(k) - dp_truth(t_k + horizon)| over samples whose target exists."""
    target_t = np.asarray(obs_t_s) + horizon_s
    ok = target_t <= truth_t_s[-1]
    if not np.any(ok):
        return float("nan"), float("nan")
    err = np.asarray(pred_dp_pa)[ok] - np.interp(target_t[ok], truth_t_s, truth_dp_pa)
    return float(np.sqrt(np.mean(err * err))), float(np.max(np.abs(err)))


def score(
    truth_t_s: np.ndarray,
    truth_dp_pa: np.ndarray,
    obs_t_s: np.ndarray,
    pred_dp_pa: np.ndarray,
    alarm: np.ndarray,
    horizon_s: float,
    *,
    hysteresis_pa: float = DEFAULT_HYSTERESIS_PA,
    window_s: float = DEFAULT_WINDOW_S,
    crossings: list[Crossing] | None = None,
    graze_s: float | None = None,
) -> dict:
    """Lead time per crossing, false alarms, missed crossings, prediction RMS/max error."""
    if crossings is None:
        crossings = true_crossings(truth_t_s, truth_dp_pa, hysteresis_pa)
    graze_s = horizon_s if graze_s is None else graze_s
    onsets = alarm_onsets(obs_t_s, alarm)
    used = np.zeros(len(onsets), dtype=bool)
    rows = []
    prev = -np.inf
    for c in crossings:
        lo = max(prev, c.t_s - window_s)
        cand = np.nonzero((onsets > lo) & (onsets <= c.t_s) & ~used)[0]
        if cand.size:
            # The latest onset in the window: the episode running into the crossing.
            j = int(cand[-1])
            used[cand] = True
            t_alarm = float(onsets[j])
            rows.append(
                {
                    "t_true_s": float(c.t_s),
                    "t_alarm_s": t_alarm,
                    "lead_s": round(float(c.t_s) - t_alarm, 6),
                    "first": bool(c.first),
                    "direction": int(c.direction),
                    "graze": bool(c.t_s - prev < graze_s),
                }
            )
        else:
            rows.append(
                {
                    "t_true_s": float(c.t_s),
                    "t_alarm_s": None,
                    "lead_s": None,
                    "first": bool(c.first),
                    "direction": int(c.direction),
                    "graze": bool(c.t_s - prev < graze_s),
                }
            )
        prev = c.t_s
    rms, mx = prediction_errors(truth_t_s, truth_dp_pa, obs_t_s, pred_dp_pa, horizon_s)
    leads = [r["lead_s"] for r in rows if r["lead_s"] is not None]
    clear = [r["lead_s"] for r in rows if r["lead_s"] is not None and not r["graze"]]
    first = [r["lead_s"] for r in rows if r["first"] and r["lead_s"] is not None]
    return {
        "crossings": rows,
        "false_alarms": int(np.sum(~used)),
        "missed": int(sum(r["lead_s"] is None for r in rows)),
        "grazes": int(sum(r["graze"] for r in rows)),
        "missed_grazes": int(sum(r["graze"] and r["lead_s"] is None for r in rows)),
        "lead_min_clear_s": min(clear) if clear else None,
        "rms_error_pa": rms,
        "max_error_pa": mx,
        "lead_min_s": min(leads) if leads else None,
        "lead_median_s": float(np.median(leads)) if leads else None,
        "first_lead_s": first,
    }
