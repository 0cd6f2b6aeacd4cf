"""The strict definition of lead (observer.scoring): hand-built dp and alarm traces, one per
rule, the expected leads and counts computed here from the traces' own numbers."""

import numpy as np
import pytest

from observer.scoring import DEFAULT_DROPOUT_S, alarm_episodes, score, true_crossings

DT_TRUTH = 0.001
T = 0.005  # the observer's sample period
HORIZON = 0.05
T_CROSS = 1.0023  # between samples of both clocks, so no sample sits on it
SLOPE = 20e5  # Pa/s: dp falls through zero at T_CROSS


def _truth(dp_of_t):
    t = np.arange(0.0, 2.0, DT_TRUTH)
    return t, dp_of_t(t)


def _falling(t):
    return SLOPE * (T_CROSS - t)


def _obs_t():
    return np.arange(0.0, 2.0, T)


def _alarm(t, *spans):
    """On at the observer samples inside any [a, b] of ``spans``."""
    on = np.zeros(t.shape, dtype=bool)
    for a, b in spans:
        on |= (t >= a - 1e-9) & (t <= b + 1e-9)
    return on


def _score(truth_t, truth_dp, t, on):
    return score(truth_t, truth_dp, t, np.zeros_like(t), on, HORIZON)


def _last_sample_before(t, instant):
    return float(t[t <= instant][-1])


def test_the_hand_built_crossing_is_where_the_trace_says():
    truth_t, truth_dp = _truth(_falling)
    (c,) = true_crossings(truth_t, truth_dp)
    assert c.t_s == pytest.approx(T_CROSS, abs=1e-9)
    assert c.direction == -1


def test_an_alarm_off_before_the_crossing_is_a_miss_not_a_lead():
    truth_t, truth_dp = _truth(_falling)
    t = _obs_t()
    onset = 0.8
    # off 25 ms before the crossing: more than one sample early
    early = _score(truth_t, truth_dp, t, _alarm(t, (onset, T_CROSS - 0.025)))
    assert early["missed"] == 1 and early["crossings"][0]["lead_s"] is None
    # ... but a real crossing followed it within the horizon: not false either
    assert early["false_alarms"] == 0 and early["shallow_alarms"] == 1
    # on at the last sample before the crossing (within one sample): the lead from its onset
    last = _last_sample_before(t, T_CROSS)
    on_time = _score(truth_t, truth_dp, t, _alarm(t, (onset, last)))
    assert on_time["missed"] == 0 and on_time["false_alarms"] == 0
    assert on_time["crossings"][0]["lead_s"] == pytest.approx(T_CROSS - onset, abs=1e-6)
    # off one sample before that: more than one sample before the crossing
    one_early = _score(truth_t, truth_dp, t, _alarm(t, (onset, last - T)))
    assert T_CROSS - (last - T) > T
    assert one_early["missed"] == 1


def test_a_short_drop_out_does_not_split_the_episode():
    truth_t, truth_dp = _truth(_falling)
    t = _obs_t()
    onset, gap_start = 0.7, 0.9
    n_short = int(round(DEFAULT_DROPOUT_S / T)) - 1  # off samples shorter than the drop-out
    n_long = int(round(DEFAULT_DROPOUT_S / T)) + 1
    end = _last_sample_before(t, T_CROSS) + 0.05  # on past the crossing
    for n_off, merged in ((n_short, True), (n_long, False)):
        resume = gap_start + (n_off + 1) * T  # first on-sample after the gap
        on = _alarm(t, (onset, gap_start), (resume, end))
        assert np.sum(~on[(t > gap_start + 1e-9) & (t < resume - 1e-9)]) == n_off
        s = _score(truth_t, truth_dp, t, on)
        lead = s["crossings"][0]["lead_s"]
        if merged:
            assert s["episodes"] == 1
            assert lead == pytest.approx(T_CROSS - onset, abs=1e-6)
            assert s["false_alarms"] == 0
        else:
            # two episodes: the crossing's lead from the second; the first foresaw nothing
            # within its horizon (it ended more than a horizon before the crossing)
            assert s["episodes"] == 2
            assert lead == pytest.approx(T_CROSS - resume, abs=1e-6)
            assert gap_start + HORIZON < T_CROSS
            assert s["false_alarms"] == 1


def test_a_drop_out_across_a_crossing_is_not_bridged():
    t = _obs_t()
    on = _alarm(t, (0.5, 0.6), (0.61, 0.7))
    one = alarm_episodes(t, on, 0.02)
    two = alarm_episodes(t, on, 0.02, np.array([0.603]))
    assert len(one) == 1 and one[0] == pytest.approx((0.5, 0.7))
    assert len(two) == 2
    # an alarm on at its crossing, carried past it and back after a one-sample drop: the run
    # after the drop is the next approach's, not the old episode's
    after = alarm_episodes(t, on, 0.02, np.array([0.58]))
    assert len(after) == 2 and after[1][0] == pytest.approx(0.61)


def test_a_warning_held_for_the_whole_approach_counts_in_full():
    truth_t, truth_dp = _truth(_falling)
    t = _obs_t()
    onset = 0.55  # 452 ms ahead: longer than any fixed window of a horizon or three
    s = _score(truth_t, truth_dp, t, _alarm(t, (onset, T_CROSS + 0.02)))
    assert s["missed"] == 0 and s["false_alarms"] == 0
    assert s["crossings"][0]["lead_s"] == pytest.approx(T_CROSS - onset, abs=1e-6)
    # a cap, when asked for, still applies
    capped = score(
        truth_t,
        truth_dp,
        t,
        np.zeros_like(t),
        _alarm(t, (onset, T_CROSS + 0.02)),
        HORIZON,
        window_s=0.15,
    )
    assert capped["missed"] == 1


def test_an_alarm_before_a_shallow_real_sign_change_is_not_false():
    depth = 1.0e5  # 1 bar below zero: shallower than the 2 bar hysteresis band

    def dip(floor_pa):
        # +20 bar, a V down to floor_pa at 1.0 s and back, +20 bar again
        return lambda t: np.minimum(20e5, floor_pa + 200e5 * np.abs(t - 1.0))

    t = _obs_t()
    on = _alarm(t, (0.9, 0.99))
    truth_t, shallow_dp = _truth(dip(-depth))
    assert shallow_dp.min() == pytest.approx(-depth) and not true_crossings(truth_t, shallow_dp)
    s = _score(truth_t, shallow_dp, t, on)
    assert s["false_alarms"] == 0 and s["shallow_alarms"] == 1 and s["missed"] == 0
    # the same alarm where dp stays above zero (a dip to +1 bar) is false
    truth_t, positive_dp = _truth(dip(+depth))
    assert positive_dp.min() > 0.0
    s = _score(truth_t, positive_dp, t, on)
    assert s["false_alarms"] == 1 and s["shallow_alarms"] == 0


def test_an_episode_credits_one_crossing_only():
    # dp falls through zero at T_CROSS and rises back through at T_CROSS + 0.3
    truth_t, truth_dp = _truth(
        lambda t: np.where(t < T_CROSS + 0.15, _falling(t), SLOPE * (t - T_CROSS - 0.3))
    )
    crossings = true_crossings(truth_t, truth_dp)
    assert len(crossings) == 2
    t = _obs_t()
    onset = 0.9
    s = _score(truth_t, truth_dp, t, _alarm(t, (onset, T_CROSS + 0.4)))  # on over both
    leads = [c["lead_s"] for c in s["crossings"]]
    assert leads[0] == pytest.approx(T_CROSS - onset, abs=1e-6)
    assert leads[1] is None and s["missed"] == 1
