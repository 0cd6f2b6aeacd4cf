"""Displacement-controlled skid-steer boom lift: the machine, its runs and its tools.

The hydraulic equations live in :mod:`hydraulics`, the observer in :mod:`observer`;
this package owns the multibody machine, scenarios, the simulation loop, recordings and the CLI.
"""

from importlib.metadata import PackageNotFoundError, version

from skidsteer.machine.multibody import (
    PAYLOAD_MAX_KG,
    Machine,
    OperatingPoint,
    load_model,
)

try:
    __version__ = version("skidsteer-dc")
except PackageNotFoundError:  # run from a source tree that was not installed
    __version__ = "0+unknown"

__all__ = ["PAYLOAD_MAX_KG", "Machine", "OperatingPoint", "__version__", "load_model"]
