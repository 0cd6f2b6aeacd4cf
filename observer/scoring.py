"""Scoring predictions of the pump-mode switch against the multibody truth (arrays only).

A true crossing is a sign change of the truth dp = p_A - p_B through a hysteresis band: the
dp must leave the band on the other side (|dp| > ``hysteresis_pa``) for the change to count,
and the crossing time is the last zero passage before it left (linear interpolation).

**Lead**, the one definition every table, test and figure here uses (:func:`score`):

1. *Episodes.* An alarm episode is a run of observer samples with the alarm on. Two runs
   separated by fewer than ``dropout_s`` of alarm-off samples, with no true crossing since
   the first one's onset (an approach ends at its crossing), are one episode: a drop-out
   inside one approach does not split it (nor cut its lead).
2. *On at the crossing.* An episode counts for a crossing only if it started at or before the
   crossing and was still on at an observer sample no more than one sample period before it
   (its last on-sample t_last >= t_crossing - T). An alarm that went off before the crossing
   predicted nothing the operator could still use: the crossing is missed.
3. *The whole approach.* The episode may start any time after the previous crossing (a
   warning held for as long as the approach lasts counts in full); its lead is
   t_crossing - t_onset. ``window_s``, if given, caps how early the onset may be.
4. *False alarms.* An episode that counts for no crossing is false unless the truth dp changes
   sign (any zero passage, of any depth, also one shallower than the hysteresis band) between
   its onset and one horizon after its last on-sample: such an alarm foresaw a real sign
   change and is counted apart (``shallow_alarms``: a sign change shallower than the band, or
   a crossing the alarm was off for), neither false nor a lead.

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
#: No cap on how early an onset may come: a warning may last the whole approach (rule 3).
DEFAULT_WINDOW_S: float | None = None
#: Rule 1: alarm-off gaps shorter than this inside one approach do not split an episode.
#: Assumed, typical: 20 ms (four 5 ms samples), under half the observer's 50 ms horizon, so a
#: gap of a horizon's length still ends an episode; it bridges the 5-10 ms drop-outs that
#: sensor noise gives the debounced alarm near its threshold.
DEFAULT_DROPOUT_S = 0.02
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


def alarm_episodes(
    t_s: np.ndarray,
    alarm: np.ndarray,
    dropout_s: float = DEFAULT_DROPOUT_S,
    crossing_times_s: np.ndarray | None = None,
) -> list[tuple[float, float]]:
    """The alarm's episodes as (first on-sample time, last on-sample time), rule 1 of the
    module docstring: runs of on-samples, merged across an off-gap shorter than ``dropout_s``
    when no crossing time of ``crossing_times_s`` lies between the earlier episode's onset
    and the later run's first on-sample."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(alarm, dtype=bool)
    if a.size == 0:
        return []
    padded = np.concatenate([[False], a, [False]])
    edges = np.diff(padded.astype(np.int8))
    starts = np.nonzero(edges == 1)[0]
    ends = np.nonzero(edges == -1)[0] - 1  # index of the last on-sample of each run
    cross = np.asarray([] if crossing_times_s is None else crossing_times_s, dtype=float)
    out: list[list[float]] = []
    for i0, i1 in zip(starts, ends, strict=True):
        t0, t1 = float(t[i0]), float(t[i1])
        if out:
            first_on, last_on = out[-1]
            # the gap is the off time between the two runs: (t0 - last_on) less one sample
            gap = t0 - last_on - (t[i0] - t[i0 - 1])
            # one approach ends at a crossing: a run that already spans one is not extended
            between = np.any((cross > first_on) & (cross < t0))
            if gap < dropout_s - 1e-12 and not between:
                out[-1][1] = t1
                continue
        out.append([t0, t1])
    return [(a0, a1) for a0, a1 in out]


def _sign_changes(t_s: np.ndarray, dp_pa: np.ndarray) -> np.ndarray:
    """Times of every zero passage of ``dp_pa`` (any depth), linearly interpolated."""
    t = np.asarray(t_s, dtype=float)
    dp = np.asarray(dp_pa, dtype=float)
    pos = dp > 0.0
    i = np.nonzero(pos[1:] != pos[:-1])[0]
    a, b = dp[i], dp[i + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(a != b, a / (a - b), 1.0)
    return t[i] + (t[i + 1] - t[i]) * frac


def score(
    truth_t_s: np.ndarray,
    truth_dp_pa: np.ndarray,
    obs_t_s: np.ndarray,
    pred_dp_pa: np.ndarray,
    alarm: np.ndarray,
    horizon_s: float,
    *,
    hysteresis_pa: float = DEFAULT_HYSTERESIS_PA,
    window_s: float | None = DEFAULT_WINDOW_S,
    dropout_s: float = DEFAULT_DROPOUT_S,
    crossings: list[Crossing] | None = None,
    graze_s: float | None = None,
) -> dict:
    """Lead time per crossing, false alarms, missed crossings, prediction RMS/max error, by
    the rules of the module docstring (episodes with drop-outs bridged, on at the crossing,
    the whole approach, false only when dp never changes sign)."""
    if crossings is None:
        crossings = true_crossings(truth_t_s, truth_dp_pa, hysteresis_pa)
    graze_s = horizon_s if graze_s is None else graze_s
    obs_t = np.asarray(obs_t_s, dtype=float)
    period = float(np.median(np.diff(obs_t))) if obs_t.size > 1 else 0.0
    t_cross = np.asarray([c.t_s for c in crossings], dtype=float)
    episodes = alarm_episodes(obs_t, alarm, dropout_s, t_cross)
    onsets = np.asarray([e[0] for e in episodes], dtype=float)
    last_on = np.asarray([e[1] for e in episodes], dtype=float)
    used = np.zeros(len(episodes), dtype=bool)
    rows = []
    prev = -np.inf
    for c in crossings:
        lo = prev if window_s is None else max(prev, c.t_s - window_s)
        # rule 2 with 3: started after the previous crossing, on within a sample of this one
        ok = (onsets > lo) & (onsets <= c.t_s) & (last_on >= c.t_s - period - 1e-9) & ~used
        cand = np.nonzero(ok)[0]
        row = {
            "t_true_s": float(c.t_s),
            "t_alarm_s": None,
            "lead_s": None,
            "first": bool(c.first),
            "direction": int(c.direction),
            "graze": bool(c.t_s - prev < graze_s),
        }
        if cand.size:
            j = int(cand[0])  # one episode runs into the crossing (drop-outs bridged)
            used[j] = True
            row["t_alarm_s"] = float(onsets[j])
            row["lead_s"] = round(float(c.t_s) - float(onsets[j]), 6)
        rows.append(row)
        prev = c.t_s
    # rule 4: an unmatched episode followed by a real sign change (any depth) is not false
    zeros = _sign_changes(truth_t_s, truth_dp_pa)
    shallow = np.array(
        [
            not used[j] and bool(np.any((zeros >= onsets[j]) & (zeros <= last_on[j] + horizon_s)))
            for j in range(len(episodes))
        ],
        dtype=bool,
    )
    false = ~used & ~shallow
    rms, mx = prediction_errors(truth_t_s, truth_dp_pa, obs_t_s, pred_dp_pa, horizon_s)
    leads = [r["lead_s"] for r in rows if r["lead_s"] is not None]
    clear = [r["lead_s"] for r in rows if r["lead_s"] is not None and not r["graze"]]
    first = [r["lead_s"] for r in rows if r["first"] and r["lead_s"] is not None]
    return {
        "crossings": rows,
        "episodes": len(episodes),
        "false_alarms": int(np.sum(false)),
        "false_alarm_times_s": [float(v) for v in onsets[false]],
        "shallow_alarms": int(np.sum(shallow)),
        "missed": int(sum(r["lead_s"] is None for r in rows)),
        "grazes": int(sum(r["graze"] for r in rows)),
        "missed_grazes": int(sum(r["graze"] and r["lead_s"] is None for r in rows)),
        "lead_min_clear_s": min(clear) if clear else None,
        "rms_error_pa": rms,
        "max_error_pa": mx,
        "lead_min_s": min(leads) if leads else None,
        "lead_p10_s": float(np.percentile(leads, 10)) if leads else None,
        "lead_median_s": float(np.median(leads)) if leads else None,
        "first_lead_s": first,
    }
