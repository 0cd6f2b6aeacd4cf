"""The predictive pump-mode observer's side: linear model (Eq. 10-17) and its analysis.

This package never imports :mod:`skidsteer` (dependencies run skidsteer -> hydraulics,
observer); it takes the operating point (m_eq, F_L) from its caller and the parameter set from
:mod:`hydraulics`.
"""

from observer.linear_model import (
    DEFAULT_SAMPLE_TIME_S,
    NOMINAL_PAYLOAD_KG,
    NOMINAL_PHI_RAD,
    DiscreteModel,
    LinearisationPoint,
    LinearModel,
    ModelError,
    PoleRow,
)

__all__ = [
    "DEFAULT_SAMPLE_TIME_S",
    "NOMINAL_PAYLOAD_KG",
    "NOMINAL_PHI_RAD",
    "DiscreteModel",
    "LinearModel",
    "LinearisationPoint",
    "ModelError",
    "PoleRow",
]
