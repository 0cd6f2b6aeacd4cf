"""Velocity control of the lift: joystick -> velocity demand -> pump displacement command.

The cascade of the paper ("position/velocity control ... with the pump displacement feedback as
an inner loop"): the inner displacement loop is the pump model's first-order tau_p; this outer
level maps the operator's velocity demand to V_d. The baseline uses the quadrant I/IV mapping
of Eq. 1 (v = n V / A_p) in both directions, so a switch to quadrant III at the same V makes
the boom 1/alpha faster: that is the uncontrolled behaviour the paper shows in Fig. 3.

The operator's command reaches the controller through a reference delay of
``reference_delay_s`` (default: the observer horizon, 30 ms), so that the observer knows the
next inputs in advance (paper, "delay the present").
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from hydraulics.circuit import HydraulicParams
from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class ControlParams(Parameters):
    period_s: float = param(0.005, "s", "paper: digital sampling time T = 5 ms", gt=0.0, le=0.1)
    reference_delay_s: float = param(
        0.050,
        "s",
        "= the observer horizon (10 x 5 ms; paper: 30 ms; under 0.1 s an operator does not "
        "notice); 0 allowed",
        ge=0.0,
        le=0.5,
    )
    transport_delay_s: float = param(
        0.0,
        "s",
        "paper: optional D/A transport delay to the pump valve; off by default",
        ge=0.0,
        le=0.5,
    )
    velocity_max_mps: float = param(
        0.0, "m/s", "0 = n V_max / A_p, the pump's full-flow speed in quadrants I/IV", ge=0.0
    )


def samples(duration_s: float, period_s: float) -> int:
    """Whole number of samples in ``duration_s`` (rounded, so 0.030 / 0.005 gives 6)."""
    return int(math.floor(duration_s / period_s + 0.5))


class DelayLine:
    """A fixed delay of n samples (n = 0 passes through)."""

    def __init__(self, n: int, initial: float = 0.0) -> None:
        self.n = n
        self._buf: deque[float] = deque([initial] * n, maxlen=n if n > 0 else None)

    def push(self, value: float) -> float:
        if self.n == 0:
            return value
        out = self._buf[0]
        self._buf.append(value)
        return out

    def contents(self) -> list[float]:
        """Values queued, oldest first: the inputs the plant will see over the next n samples."""
        return list(self._buf)


class BaselineVelocityController:
    """V_d = A_p v_d / n with v_d = u v_max: the I/IV mapping of Eq. 1 in all quadrants."""

    name = "baseline"

    def __init__(self, params: HydraulicParams, control: ControlParams) -> None:
        self.params = params
        self.control = control
        pump = params.pump
        a_p = params.cylinder.piston_area_m2
        v_full = pump.speed_rev_s * pump.displacement_max_m3 / a_p
        self.velocity_max_mps = control.velocity_max_mps or v_full
        self._disp_per_velocity = a_p / pump.speed_rev_s

    def velocity_demand_mps(self, joystick: float) -> float:
        return joystick * self.velocity_max_mps

    def displacement_command_m3(self, joystick_delayed: float) -> float:
        vmax = self.params.pump.displacement_max_m3
        disp = self._disp_per_velocity * self.velocity_demand_mps(joystick_delayed)
        return min(max(disp, -vmax), vmax)

    def planned_command_m3(self, joystick_delayed: float) -> float:
        """The command the controller means to apply (what the observer is told is coming)."""
        return self.displacement_command_m3(joystick_delayed)

    def planned_commands_m3(self, joysticks: list[float]) -> list[float]:
        """:meth:`planned_command_m3` of each queued joystick value (the same floats)."""
        if type(self).planned_command_m3 is not BaselineVelocityController.planned_command_m3:
            return [self.planned_command_m3(u) for u in joysticks]
        k, v = self._disp_per_velocity, self.velocity_max_mps
        vmax = self.params.pump.displacement_max_m3
        return [min(max(k * (u * v), -vmax), vmax) for u in joysticks]


@dataclass(frozen=True)
class PredictiveControlParams(Parameters):
    guard_pa: float = param(
        4.0e5,
        "Pa",
        "chosen (docs/control.md, robustness sweep): lowest predicted dp the governor lets "
        "the plan reach in quadrant IV",
        ge=0.0,
        le=50e5,
    )
    switch_pa: float = param(
        2.0e5,
        "Pa",
        "chosen: a predicted dp below -this takes the alpha mapping of quadrant III",
        ge=0.0,
        le=50e5,
    )
    relax_per_s: float = param(
        1.0,
        "V_max/s",
        "chosen: rate at which a held command may still grow while guarded",
        ge=0.0,
        le=100.0,
    )
    dwell_s: float = param(
        0.0,
        "s",
        "chosen: least time in the quadrant-III mapping before returning (0: none; a dwell "
        "makes the return a step that excites the resonance)",
        ge=0.0,
        le=5.0,
    )


class PredictiveVelocityController(BaselineVelocityController):
    """Four-quadrant velocity control on the observer's prediction (docs/control.md).

    1. Pressure shaping over the horizon: while lowering in IV, if the prediction of the
       planned inputs says dp is falling below ``guard_pa``, the command's magnitude may grow
       only at ``relax_per_s``: gravity is not asked for more acceleration than it can give.
    2. If the prediction still crosses (by more than ``switch_pa``), the Eq. 1 mapping of III,
       V_d = alpha A_p v_d / n, is taken before the switch (the pump lags tau_p), so the
       velocity stays continuous instead of jumping by 1/alpha; it is kept at least
       ``dwell_s`` and left once measured and predicted dp are back above ``guard_pa``.
    """

    name = "predictive"

    def __init__(
        self,
        params: HydraulicParams,
        control: ControlParams,
        predictive: PredictiveControlParams | None = None,
    ) -> None:
        super().__init__(params, control)
        self.predictive = predictive or PredictiveControlParams()
        self.alpha = params.cylinder.area_ratio
        self.mode_iii = False
        self.mode_time_s = 0.0
        self.last_m3 = 0.0

    def planned_command_m3(self, joystick_delayed: float) -> float:
        base = super().displacement_command_m3(joystick_delayed)
        if base < 0.0 and self.mode_iii:
            return self.alpha * base
        return base

    def govern_m3(self, planned_m3: float, dp_meas_pa: float, dp_plan_pa: float) -> float:
        """The command to apply now, given the observer's prediction of the plan."""
        pc = self.predictive
        self.mode_time_s += self.control.period_s
        if planned_m3 >= 0.0:
            self.mode_iii = False
            self.last_m3 = planned_m3
            return planned_m3
        out = planned_m3
        if not self.mode_iii:
            hold = min(self.last_m3, 0.0)
            if planned_m3 < hold and dp_plan_pa < pc.guard_pa and dp_plan_pa < dp_meas_pa:
                # Speeding up now would take dp below the guard: let gravity catch up.
                step = pc.relax_per_s * self.params.pump.displacement_max_m3 * self.control.period_s
                out = max(planned_m3, hold - step)
            if dp_plan_pa < -pc.switch_pa and dp_meas_pa < pc.guard_pa:
                # Quadrant III is coming anyway: take its mapping now, the pump lags tau_p.
                self.mode_iii = True
                self.mode_time_s = 0.0
                out = self.alpha * planned_m3
        elif (
            self.mode_time_s >= pc.dwell_s and dp_meas_pa > pc.guard_pa and dp_plan_pa > pc.guard_pa
        ):
            self.mode_iii = False
            self.mode_time_s = 0.0
            out = planned_m3 / self.alpha
        self.last_m3 = out
        return out
