"""The full parameter set of a run, with dotted names for ``--set`` and ``skidsteer params``."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from hydraulics.circuit import HydraulicParams
from hydraulics.parameters import (
    ParameterRow,
    Parameters,
    flag,
    iter_parameters,
    param,
    replace_dotted,
)
from observer.alarms import PractitionerParams
from observer.predictive import ObserverParams
from skidsteer.run.control import ControlParams, PredictiveControlParams
from skidsteer.run.sensors import SensorParams


@dataclass(frozen=True)
class SimulationParams(Parameters):
    timestep_s: float = param(
        1e-3,
        "s",
        "chosen: 0.5 bar against dt/8 (tests/test_hydraulics.py convergence)",
        gt=0.0,
        le=5e-3,
    )
    tf_rate_hz: float = param(50.0, "Hz", "DESIGN section 7: /tf at 50-100 Hz", gt=0.0, le=1000)
    native: bool = flag(
        True,
        "chosen: 1 = the compiled callback (hydraulics.native), 0 = the Python one; the same "
        "bits, about 5x apart in speed",
    )
    stage_timers: bool = flag(
        False,
        "chosen: 1 = MuJoCo's stage timers in MjData.timer (profiling), 0 = off: a run reads "
        "none of them and a lone machine steps faster without (benchmarks/bench_speed.py)",
    )


@dataclass(frozen=True)
class RunParams(Parameters):
    hydraulics: HydraulicParams = field(default_factory=HydraulicParams)
    control: ControlParams = field(default_factory=ControlParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    observer: ObserverParams = field(default_factory=ObserverParams)
    predictive: PredictiveControlParams = field(default_factory=PredictiveControlParams)
    practitioner: PractitionerParams = field(default_factory=PractitionerParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)

    def rows(self) -> list[ParameterRow]:
        rows = self.hydraulics.rows()
        for group in ("control", "predictive", "sensors", "observer", "practitioner", "simulation"):
            rows += list(iter_parameters(getattr(self, group), group))
        return rows

    def with_override(self, name: str, value: float) -> RunParams:
        """A copy with the dotted parameter ``name`` set to ``value`` (validated)."""
        groups = [f.name for f in dataclasses.fields(self)]
        head = name.split(".")[0]
        if head not in groups:
            raise KeyError(
                f"unknown parameter {name!r}: names start with one of {', '.join(groups)} "
                "(see `skidsteer params`)"
            )
        if not isinstance(value, bool) and (
            not isinstance(value, int | float) or not math.isfinite(value)
        ):
            raise ValueError(f"{name}={value!r} is not a finite number")
        if head == "hydraulics":
            return dataclasses.replace(self, hydraulics=self.hydraulics.with_override(name, value))
        group = getattr(self, head)
        return dataclasses.replace(
            self, **{head: replace_dotted(group, name.split(".")[1:], value, name)}
        )

    def with_overrides(self, overrides: dict[str, float]) -> RunParams:
        out = self
        for k in sorted(overrides):
            out = out.with_override(k, overrides[k])
        return out

    def as_flat_dict(self) -> dict[str, float]:
        return {r.name: r.value for r in self.rows()}
