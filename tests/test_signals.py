"""The one signal table: the run's columns, the recording's protobuf schema, the CSV export,
the viewer's plots and the score's predictors all come from ``skidsteer.signals.SIGNALS``."""

import dataclasses

import numpy as np

from skidsteer import signals
from skidsteer.records import recording
from skidsteer.run import scoring, simulation
from skidsteer.run.scenarios import resolve
from skidsteer.signals import SIGNALS, Plot, Signal
from skidsteer.views import viewer

NEW = Signal(
    "valve_opening_a",
    "-",
    "boom",
    "double",
    "A-side check valve's poppet lift over its full lift",
    display_scale=100.0,
    display_unit="%",
    plots=(Plot("plots/valves", "POCV A opening", "green"),),
)


def _fields(fdp, message: str) -> list[tuple[str, int]]:
    msg = next(m for m in fdp.message_type if m.name == message)
    return [(f.name, f.number) for f in msg.field]


def test_a_new_signal_appears_in_schema_csv_and_viewer():
    table = (*SIGNALS, NEW)
    fields = _fields(recording.file_descriptor(table), "BoomState")
    n_boom = len(signals.channel("boom"))
    # appended at the end of its channel: the field numbers of older files stay
    assert fields[-1] == ("valve_opening_a", n_boom + 1)
    assert fields[:-1] == _fields(recording.file_descriptor(), "BoomState")
    assert signals.csv_header("boom", table).split(",")[-1] == "valve_opening_a"
    assert "valve_opening_a" not in signals.csv_header("boom")
    plots = {p.entity: p for p in viewer.plots_from(table)}
    assert [s.field for s in plots["plots/valves"].series] == ["valve_opening_a"]
    assert plots["plots/valves"].series[0].name == "POCV A opening [%]"
    assert plots["plots/valves"].series[0].scale == 100.0
    assert "plots/valves" not in {p.entity for p in viewer.plots_from()}


def test_the_modules_take_their_lists_from_the_table():
    assert simulation.BOOM_SIGNALS == recording.BOOM_FIELDS == signals.names("boom")
    assert simulation.OBSERVER_SIGNALS == recording.OBSERVER_FIELDS == signals.names("observer")
    assert scoring.PREDICTORS == signals.predictors()
    assert set(scoring.PREDICTORS) == {"observer"}
    assert set(scoring.RMS_BASELINES.values()) <= set(signals.names("observer"))
    assert {s.field for p in viewer.PLOTS for s in p.series} == {s.name for s in SIGNALS if s.plots}
    kinds = {f.name: f.type for f in recording.BoomState.DESCRIPTOR.fields}
    assert kinds["quadrant"] == recording.descriptor_pb2.FieldDescriptorProto.TYPE_INT32
    assert kinds["dp_pa"] == recording.descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE
    assert [s.field for p in viewer.PLOTS if p.step for s in p.series] == ["quadrant"]


def test_a_run_has_every_signal_of_the_table_with_its_kind():
    sc = dataclasses.replace(resolve("lower-fast"), duration_s=0.05)
    run = simulation.simulate(sc, 0.0)
    assert tuple(run.boom) == signals.names("boom")
    assert tuple(run.observer) == signals.names("observer")
    for sig in signals.channel("observer"):
        assert (run.observer[sig.name].dtype == np.bool_) == (sig.kind == "bool"), sig.name


def test_csv_columns_follow_the_table_then_keep_unknown_ones():
    have = ["x_m", "t_s", "future_signal", "dp_pa"]
    assert signals.csv_columns(have, "boom") == ["t_s", "x_m", "dp_pa", "future_signal"]


def test_a_plot_cannot_mix_channels():
    bad = dataclasses.replace(NEW, channel="observer", plots=(Plot("plots/phi", "x", "red"),))
    try:
        viewer.plots_from((*SIGNALS, bad))
    except ValueError as exc:
        assert "plots/phi" in str(exc)
    else:
        raise AssertionError("a plot mixing /boom and /observer rows was accepted")
