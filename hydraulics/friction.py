"""Seal friction of the lift cylinders (both together): Coulomb, Stribeck and viscous parts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class FrictionParams(Parameters):
    coulomb_n: float = param(1500.0, "N", "assumed, typical: 0.75 kN per 63.5 mm cylinder", ge=0.0)
    breakaway_n: float = param(2500.0, "N", "assumed, typical: breakaway 1.7 x Coulomb", ge=0.0)
    stribeck_velocity_mps: float = param(0.02, "m/s", "assumed, typical for rod seals", gt=0.0)
    coulomb_velocity_mps: float = param(
        0.0005,
        "m/s",
        "assumed: tanh smoothing through zero velocity (Simscape form), below the holding "
        "creep so that a creeping seal carries its whole Coulomb force",
        gt=0.0,
    )
    viscous_n_s_m: float = param(8000.0, "N s/m", "DESIGN section 5: c_v = 8 kN s/m", ge=0.0)
    pressure_coefficient_m2: float = param(
        0.0,
        "N/Pa",
        "Simscape Cylinder Friction: Coulomb part grows with pA + pB; off by default",
        ge=0.0,
    )

    def check(self) -> None:
        """The parameters together (after every override): an inverted Stribeck hump, friction
        falling at standstill, is no seal's."""
        if self.breakaway_n < self.coulomb_n:
            raise ValueError(
                f"hydraulics.friction.breakaway_n={self.breakaway_n!r} is below coulomb_n="
                f"{self.coulomb_n!r}; allowed breakaway_n >= coulomb_n [N]"
            )


def friction_force(
    v_mps: np.ndarray, p_a_pa: np.ndarray, p_b_pa: np.ndarray, fr: FrictionParams
) -> np.ndarray:
    """F_f(v): Stribeck curve times tanh(v / v_c) plus c_v v; odd in v and smooth through zero.

    F_f = [F_C + (F_brk - F_C) exp(-(v/v_St)^2)] tanh(v/v_C) + c_v v,
    with F_C optionally raised by f_p (p_A + p_B) (pressure-dependent seal preload).
    """
    v = np.asarray(v_mps)
    coulomb = fr.coulomb_n + fr.pressure_coefficient_m2 * np.maximum(
        np.asarray(p_a_pa) + np.asarray(p_b_pa), 0.0
    )
    breakaway = coulomb + (fr.breakaway_n - fr.coulomb_n)
    stribeck = coulomb + (breakaway - coulomb) * np.exp(-((v / fr.stribeck_velocity_mps) ** 2))
    return stribeck * np.tanh(v / fr.coulomb_velocity_mps) + fr.viscous_n_s_m * v
