"""The alarm's episode rules (observer.alarms.debounced_alarm) and the scoring's crossing,
lead, false-alarm and graze rules (observer.scoring) on hand-built traces, the expected flags
and figures written out here sample by sample."""

from __future__ import annotations

import numpy as np

from observer import scoring
from observer.alarms import debounced_alarm

T = 0.005
BAR = 1e5
KW = {"margin_pa": 3 * BAR, "arm_pa": 2 * BAR, "release_pa": 2 * BAR, "sample_time_s": T}
HOLD_S = 4 * T  # four samples


def _flags(spec: list[tuple[int, int]]) -> np.ndarray:
    """A bool trace from (value, count) runs."""
    return np.concatenate([np.full(n, bool(v)) for v, n in spec])


def _same(got: np.ndarray, want: np.ndarray, what: str) -> None:
    bad = np.flatnonzero(got != want)
    assert bad.size == 0, f"{what}: {bad.size} samples differ, first at {bad[:5].tolist()}"


def _alarm(dp, pred, hold_s=HOLD_S, **kw):
    return debounced_alarm(
        np.asarray(dp, float), np.asarray(pred, float), hold_s=hold_s, **(KW | kw)
    )


def test_a_crossing_ends_the_episode_and_the_flag_drops_one_sample():
    """dp +20 bar for 10 samples, then -20 bar. The prediction comes within the margin at
    sample 5 (onset); at sample 10 the measured dp is armed on the other side: the crossing
    came, the episode ends, though the prediction (0 bar) is still inside the margin there;
    a new episode starts at sample 11, not 10 (the one-sample drop)."""
    dp = [20 * BAR] * 10 + [-20 * BAR] * 10
    pred = [20 * BAR] * 5 + [0.0] * 15
    _same(_alarm(dp, pred), _flags([(0, 5), (1, 5), (0, 1), (1, 9)]), "crossing ends it")


def test_the_episode_lasts_its_hold_then_ends_above_the_release():
    """dp 30 bar throughout. One sample of prediction at 2 bar (inside the 3 bar margin),
    then 10 bar: the episode holds 4 samples (hold_s / T) and ends at the first armed
    sample past the hold with the prediction above margin + release (5 bar)."""
    dp = [30 * BAR] * 20
    pred = [30 * BAR] * 3 + [2 * BAR] + [10 * BAR] * 16
    _same(_alarm(dp, pred), _flags([(0, 3), (1, 4), (0, 13)]), "hold")


def test_hysteresis_keeps_the_episode_between_margin_and_release():
    """Prediction 2 bar for 2 samples, then 4 bar (above the margin, below margin + release)
    for 8, then 6 bar: on from the onset until the prediction clears 5 bar."""
    dp = [30 * BAR] * 20
    pred = [30 * BAR] * 3 + [2 * BAR] * 2 + [4 * BAR] * 8 + [6 * BAR] * 7
    _same(_alarm(dp, pred), _flags([(0, 3), (1, 10), (0, 7)]), "hysteresis")


def test_the_alarm_is_armed_only_away_from_zero():
    """Measured dp 1 bar (inside the 2 bar arming band) with a prediction of -10 bar: no
    alarm; armed at 30 bar, the same prediction raises one at once. An episode on while dp
    falls into the band is not ended there (the release needs an armed sample)."""
    dp = [1 * BAR] * 5 + [30 * BAR] * 5 + [1 * BAR] * 10
    pred = [-10 * BAR] * 10 + [20 * BAR] * 10
    _same(_alarm(dp, pred), _flags([(0, 5), (1, 15)]), "arming")


def test_the_noise_term_moves_the_onset_by_z_sigma_on_each_side():
    """z = 2 with sigma 1 bar while dp >= 0 and 0.5 bar while dp < 0: the onset level is
    3 - 2 = 1 bar above zero and 3 - 1 = 2 bar below it."""
    kw = {"z": 2.0, "sigma_pa": (1 * BAR, 0.5 * BAR)}
    pos = _alarm([30 * BAR] * 4, [1.5 * BAR, 0.9 * BAR, 0.9 * BAR, 0.9 * BAR], **kw)
    _same(pos, _flags([(0, 1), (1, 3)]), "dp >= 0: level 1 bar")
    neg = _alarm([-30 * BAR] * 4, [-2.5 * BAR, -1.5 * BAR, -1.5 * BAR, -1.5 * BAR], **kw)
    _same(neg, _flags([(0, 1), (1, 3)]), "dp < 0: level 2 bar")


# -- scoring ----------------------------------------------------------------------------------
# Truth: 10 bar cos(2 pi 1.25 t) up to 1.6 s: zero at 0.2, 0.6, 1.0, 1.4 s (0.4 s apart: only
# the first is the first of a lowering); then 10 bar with a dip to -1 bar at 1.8 s, inside
# the 2 bar band: no crossing.
TRUTH_T = np.arange(0.0, 2.0, 0.001)
OBS_T = np.arange(0.0, 2.0, T)


def _truth() -> tuple[np.ndarray, np.ndarray]:
    t = TRUTH_T
    dp = np.where(t < 1.6, 10 * BAR * np.cos(2 * np.pi * 1.25 * t), 10 * BAR)
    dp[np.abs(t - 1.8) < 0.005] = -1 * BAR
    return t, dp


def _onsets_at(times_s: list[float]) -> np.ndarray:
    """One-sample alarm episodes starting at these times."""
    a = np.zeros(OBS_T.size, dtype=bool)
    a[np.round(np.array(times_s) / T).astype(int)] = True
    return a


def test_true_crossings_are_the_zero_passages_through_the_band():
    t, dp = _truth()
    got = scoring.true_crossings(t, dp)
    want = [(0.2, -1, True), (0.6, 1, False), (1.0, -1, False), (1.4, 1, False)]
    times = [round(c.t_s, 6) for c in got]
    assert times[:4] == [w[0] for w in want], f"crossing times: measured {times}"
    assert [(c.direction, c.first) for c in got[:4]] == [(w[1], w[2]) for w in want]
    # the dip at 1.8 s stays inside the band: no crossing
    assert len(got) == 4, f"crossings: measured {len(got)}, expected 4"


def _episodes(spans_s: list[tuple[float, float]]) -> np.ndarray:
    """Alarm episodes on from each start to each end (inclusive), at the observer's samples."""
    a = np.zeros(OBS_T.size, dtype=bool)
    for start, end in spans_s:
        a[int(round(start / T)) : int(round(end / T)) + 1] = True
    return a


# Episodes held to the crossing at 0.2, 0.6 and 1.0 s (leads 40, 50, 20 ms); one at 0.50-0.52 s
# and one at 0.80-0.85 s end more than a horizon (50 ms) before the next sign change: false;
# nothing before the crossing at 1.4 s: missed (the strict lead of observer.scoring).
SPANS = [(0.16, 0.20), (0.50, 0.52), (0.55, 0.60), (0.80, 0.85), (0.98, 1.00)]


def test_leads_false_alarms_and_misses_of_hand_placed_episodes():
    t, dp = _truth()
    s = scoring.score(t, dp, OBS_T, np.zeros(OBS_T.size), _episodes(SPANS), 0.05)
    leads = [c["lead_s"] for c in s["crossings"]]
    assert leads == [0.04, 0.05, 0.02, None], f"leads: measured {leads}"
    assert (s["false_alarms"], s["missed"]) == (2, 1), (s["false_alarms"], s["missed"])
    assert s["first_lead_s"] == [0.04]


def test_a_crossing_soon_after_the_previous_one_is_a_graze():
    """With graze_s 0.45 s the crossings 0.4 s after their previous one are grazes: only the
    first is clear, so the shortest clear lead is its 40 ms; the missed one at 1.4 s is a
    graze."""
    t, dp = _truth()
    s = scoring.score(t, dp, OBS_T, np.zeros(OBS_T.size), _episodes(SPANS), 0.05, graze_s=0.45)
    got = (s["grazes"], s["missed_grazes"], s["lead_min_clear_s"])
    assert got == (3, 1, 0.04), f"(grazes, missed grazes, shortest clear lead): measured {got}"


def test_a_dip_inside_the_band_is_no_crossing_from_either_side():
    """dp at -10 bar with a rise to +1 bar (inside the 2 bar band), a step to +10 bar between
    the samples at 0.499 and 0.500 s (zero half-way), then a dip to -1 bar: one crossing."""
    t = np.arange(0.0, 1.0, 0.001)
    dp = np.where(t < 0.5, -10 * BAR, 10 * BAR)
    dp[np.abs(t - 0.3) < 0.005] = 1 * BAR
    dp[np.abs(t - 0.8) < 0.005] = -1 * BAR
    got = [(round(c.t_s, 6), c.direction) for c in scoring.true_crossings(t, dp)]
    assert got == [(0.4995, 1)], f"crossings: measured {got}, expected [(0.4995, 1)]"
