"""Displacement-controlled skid-steer boom lift: the machine, its runs and its tools.

The hydraulic equations live in :mod:`hydraulics`, the observer in :mod:`observer`;
this package owns the multibody machine, scenarios, the simulation loop, recordings and the CLI.
"""

from skidsteer.machine import (
    PAYLOAD_MAX_KG,
    Machine,
    OperatingPoint,
    load_model,
)

__all__ = ["PAYLOAD_MAX_KG", "Machine", "OperatingPoint", "load_model"]
