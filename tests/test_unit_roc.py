"""The ROC replays each alarm from a run's recording: at each alarm's own setting the replay
must be the alarm the run itself raised (the observer's, recorded by the run) or that the
evaluation raises on the same signals (the practitioner alarms, the paper's form), sample
for sample, on a realistic run that crosses (noise on both sides of zero)."""

from __future__ import annotations

import numpy as np
import pytest

from skidsteer.run.scoring import paper_form, practitioner_alarms
from skidsteer.run.sensors import sensor_overrides
from skidsteer.run.simulation import simulate
from skidsteer.studies import roc


@pytest.fixture(scope="module")
def run():
    return simulate("lower-fast", 45.0, overrides=sensor_overrides("realistic"), seed=1)


def _same(got: np.ndarray, want: np.ndarray, what: str) -> None:
    bad = int(np.sum(got != want))
    assert bad == 0, f"{what}: measured {bad} of {want.size} samples differ, limit 0"


def test_the_rocs_observer_is_the_runs_own_alarm(run):
    o = run.observer
    rec = roc._record("lower-fast 45 kg", run)
    got = roc._alarm("observer", run.params.observer.alarm_margin_pa, rec, run.params)
    _same(got, o["alarm"], "ROC observer against the run's alarm")
    # a run that tests the replay: alarms, both signs of dp, a noise term that differs by side
    assert o["alarm"].sum() > 20 and (o["dp_meas_pa"] < 0).sum() > 20
    sides = {float(v) for v in o["dp_pred_sigma_pa"]}
    assert len(sides) == 2 and min(sides) > 0


def test_the_rocs_other_alarms_are_the_evaluations(run):
    rec = roc._record("lower-fast 45 kg", run)
    pp = run.params.practitioner
    own = practitioner_alarms(run.boom, run.observer, run.params)
    for name, setting in (
        ("dp_threshold", pp.threshold_pa),
        ("dp_slope", pp.slope_margin_pa),
        ("paper_observer", paper_form(run.params).alarm_margin_pa),
    ):
        assert own[name][1].sum() > 20
        _same(roc._alarm(name, setting, rec, run.params), own[name][1], f"ROC {name}")
