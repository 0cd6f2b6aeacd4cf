"""Displacement-controlled skid-steer boom lift: the machine, its runs and its tools.

The package face: what a user needs, loaded on first use (``import skidsteer`` itself costs
nothing; ``skidsteer.simulate`` imports the run loop)::

    import skidsteer

    run = skidsteer.simulate("lower-fast", payload_kg=0.0)
    print(run.summary())
    skidsteer.save_run(run, "recordings/lower-fast_0kg.mcap")
    rec = skidsteer.read_recording("recordings/lower-fast_0kg.mcap")
    print(skidsteer.score_arrays(rec.boom, rec.observer)["observer"]["lead_min_clear_s"])

The hydraulic equations live in :mod:`hydraulics`, the observer in :mod:`observer`. Inside,
the rooms from the bottom: :mod:`skidsteer.signals` (the signal table), :mod:`.machine`,
:mod:`.run`, :mod:`.records`, :mod:`.views`, :mod:`.studies`, :mod:`.cli`.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Each public name and the module that holds it.
_FACE = {
    # a run
    "simulate": "skidsteer.run.simulation",
    "Run": "skidsteer.run.simulation",
    "simulate_batch": "skidsteer.run.batch",
    "sweep": "skidsteer.run.batch",
    "Scenario": "skidsteer.run.scenarios",
    "scenario_names": "skidsteer.run.scenarios",
    "load_scenario": "skidsteer.run.scenarios",
    "RunParams": "skidsteer.run.params",
    "score_arrays": "skidsteer.run.scoring",
    # a controller of one's own
    "Controller": "skidsteer.run.controller",
    "CompiledController": "skidsteer.run.controller",
    # records
    "save_run": "skidsteer.records.run_file",
    "read_recording": "skidsteer.records.recording",
    "Recording": "skidsteer.records.recording",
    # the machine
    "Machine": "skidsteer.machine.multibody",
    "OperatingPoint": "skidsteer.machine.multibody",
    "load_model": "skidsteer.machine.multibody",
    "PAYLOAD_MAX_KG": "skidsteer.machine.multibody",
}
#: Names the face gives a function under another name than its module's.
_RENAMED = {"scenario_names": "names", "load_scenario": "resolve"}

__all__ = sorted([*_FACE, "__version__"])


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("skidsteer-dc")
    except PackageNotFoundError:  # run from a source tree that was not installed
        return "0+unknown"


def __getattr__(name: str) -> Any:
    if name == "__version__":  # read on first use: importlib.metadata costs 0.1 s
        globals()["__version__"] = value = _version()
        return value
    module = _FACE.get(name)
    if module is None:
        raise AttributeError(f"module 'skidsteer' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), _RENAMED.get(name, name))
    globals()[name] = value  # once loaded, an ordinary attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_FACE) | {"__version__"})
