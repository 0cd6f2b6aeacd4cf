"""The parameter machinery: switches are bools, counts whole numbers, both set as numbers."""

import dataclasses

import pytest

from hydraulics.parameters import Parameters, flag, param, whole
from skidsteer.run.params import RunParams


def test_switches_and_counts_have_their_kinds():
    rp = RunParams()
    assert rp.simulation.native is True and rp.observer.scheduled is False
    assert isinstance(rp.observer.horizon_steps, int) and rp.observer.horizon_steps == 10
    assert isinstance(rp.hydraulics.cylinder.count, int)
    kinds = {
        f.name: f.metadata["kind"] for f in dataclasses.fields(rp.observer) if "kind" in f.metadata
    }
    assert kinds["charge_side"] == "bool" and kinds["horizon_steps"] == "int"
    assert kinds["alarm_margin_pa"] == "float"


def test_set_takes_0_or_1_for_a_switch_and_whole_numbers_for_a_count():
    rp = RunParams().with_overrides(
        {"observer.scheduled": 1.0, "observer.horizon_steps": 6.0, "simulation.native": 0}
    )
    assert rp.observer.scheduled is True and rp.simulation.native is False
    assert rp.observer.horizon_steps == 6 and isinstance(rp.observer.horizon_steps, int)
    with pytest.raises(ValueError, match=r"observer.scheduled=0.5: a switch, allowed 0 or 1"):
        RunParams().with_override("observer.scheduled", 0.5)
    with pytest.raises(ValueError, match=r"horizon_steps=6.5 is not a whole number"):
        RunParams().with_override("observer.horizon_steps", 6.5)
    with pytest.raises(ValueError, match=r"is not a number"):
        RunParams().with_override("observer.alarm_margin_pa", True)
    # the flat table (recordings' metadata, `skidsteer params`) holds them as numbers
    flat = rp.as_flat_dict()
    assert flat["observer.scheduled"] == 1.0 and flat["observer.horizon_steps"] == 6.0


def test_a_component_refuses_the_wrong_kind_on_construction():
    @dataclasses.dataclass(frozen=True)
    class Part(Parameters):
        on: bool = flag(True, "test")
        n: int = whole(2, "-", "test", ge=1, le=4)
        x: float = param(1.0, "m", "test", gt=0.0)

    Part()
    with pytest.raises(ValueError, match=r"Part.on=1.0 is not a switch"):
        Part(on=1.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Part.n=2.0 is not a whole number"):
        Part(n=2.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Part.n=5 is outside the allowed range \[1, 4\]"):
        Part(n=5)
