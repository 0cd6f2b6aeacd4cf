"""The displacement-controlled lift circuit (paper Fig. 1): parameters, pure physics, coupling.

Pure functions of arrays (:mod:`hydraulics.circuit`) know nothing of MuJoCo;
:mod:`hydraulics.actuator` is the thin MuJoCo wrapper. This package imports neither
``skidsteer`` nor ``observer``.
"""

from hydraulics.circuit import (
    N_STATES,
    STATE_NAMES,
    HydraulicParams,
    cylinder_force,
    derivatives,
    flows,
    holding_pressure_a,
    initial_state,
    linearly_implicit_step,
    quadrant,
)

__all__ = [
    "N_STATES",
    "STATE_NAMES",
    "HydraulicParams",
    "cylinder_force",
    "derivatives",
    "flows",
    "holding_pressure_a",
    "initial_state",
    "linearly_implicit_step",
    "quadrant",
]
