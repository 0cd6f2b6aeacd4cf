"""The actuator's step on MuJoCo's numbers, one source for both callback backends.

Per MuJoCo step the actuator reads the circuit state and the piston's length and velocity,
returns the cylinder force at that state, and advances the circuit by one linearly-implicit
step (:func:`hydraulics.circuit.step_kernel`) as the rates ``act_dot`` MuJoCo's Euler update
integrates. :func:`make_actuator_step` builds that step over a circuit's kernels: on Python
floats for the Python callbacks (:mod:`hydraulics.actuator`), compiled for the native one
(:mod:`hydraulics.native`), so both backends take the same steps to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

MAX_PROBES = 16  # MjData values a step's log row can copy (the compiled slot has room for these)

# A step follows the one before when MuJoCo's clock advanced by one timestep (to rounding).
CONTIGUOUS_S = 1e-12


def make_actuator_step(
    cylinder_force: Callable[..., float], circuit_step: Callable[..., tuple], jit: Any = None
) -> Callable[..., tuple]:
    """The actuator's step over ``cylinder_force(p_A, p_B, v, c)`` and
    ``circuit_step(state..., cmd, x, v, h, c)``, compiled by ``jit`` when given."""

    def actuator_step(s0, s1, s2, s3, s4, s5, s6, s7, cmd, x, v, t, last_t, last_v, dt, n_cyl, c):
        """One step from the state (s0..s7) at time ``t``, the piston at ``x`` moving at
        ``v``: returns (force, force per cylinder, the eight rates act_dot, the step's error
        as a fraction of its tolerance: hydraulics.step_error). ``last_t`` and ``last_v``
        are the previous step's time (NaN: none) and velocity."""
        force = cylinder_force(s1, s2, v, c)
        # The piston moves during the step: MuJoCo's semi-implicit Euler moves it by
        # dt v(t + dt), so the circuit gets that velocity (extrapolated from the last step)
        # and the mid-step position; the chambers' volumes then follow the piston's own
        # (the oil balance closes with the multibody's positions, not just the circuit's).
        if not math.isnan(last_t) and abs(t - last_t - dt) < CONTIGUOUS_S:
            v_step = v + (v - last_v)
        else:
            v_step = v
        x_mid = x + 0.5 * dt * v_step
        n0, n1, n2, n3, n4, n5, n6, n7, err = circuit_step(
            s0, s1, s2, s3, s4, s5, s6, s7, cmd, x_mid, v_step, dt, c
        )
        # MuJoCo's Euler update act + dt * act_dot then lands on the step (to rounding).
        return (
            force,
            force / n_cyl,
            (n0 - s0) / dt,
            (n1 - s1) / dt,
            (n2 - s2) / dt,
            (n3 - s3) / dt,
            (n4 - s4) / dt,
            (n5 - s5) / dt,
            (n6 - s6) / dt,
            (n7 - s7) / dt,
            err,
        )

    return jit(actuator_step) if jit is not None else actuator_step
