"""Practitioners' controllers: velocity feed-forward with pressure feedback, no prediction.

What an engineer would put on this machine without an observer, through the controller
interface (:mod:`skidsteer.run.controller`), to put the paper's claim to the test: that
feedback alone cannot stop the pump mode oscillation because "the time delay between control
input and output measurement is too long". Each reads only what the machine measures and the
operator's joystick as read now (no reference delay: without a prediction there is nothing to
wait for), and each is tuned by a rule stated in its docstring, from the nominal parameters,
not by trying it on the truth. ``--controller skidsteer.run.practitioners:CrossPortLeak``.

All three start from the feed-forward of Eq. 1 (I/IV): V_ff = A_p v_max u / n, u the joystick,
and change only lowering commands (V_ff < 0), never past zero.
"""

from __future__ import annotations

import math

import numpy as np

from hydraulics.cylinder import chamber_volumes
from skidsteer.run.controller import ControlInputs, Controller, ControllerSetup

#: The design point of the tuning rules: the empty boom near the top of its travel, where the
#: empty bucket's lowering starts and its margin is least (``skidsteer info``: m_eq 9.5 t at
#: 90 % of the lift range, cylinder extension 0.575 m).
DESIGN_M_EQ_KG = 9.5e3
DESIGN_EXTENSION_M = 0.575


def feedforward_m3(joystick: np.ndarray, setup: ControllerSetup) -> np.ndarray:
    """V_ff = A_p v_max u / n (Eq. 1, the I/IV mapping), limited to +-V_max."""
    hp = setup.params.hydraulics
    per_v = hp.cylinder.piston_area_m2 / hp.pump.speed_rev_s
    vmax = setup.displacement_max_m3
    return np.minimum(np.maximum(per_v * (joystick * setup.velocity_max_mps), -vmax), vmax)


def hydraulic_resonance(setup: ControllerSetup, m_eq_kg: float, x_m: float) -> tuple[float, float]:
    """The cylinder's oil-spring stiffness k_h = K (A_A^2 / V_A + A_B^2 / V_B) [N/m] at
    extension ``x_m`` and its undamped resonance omega_h = sqrt(k_h / m_eq) [rad/s] (Eq. 5-8
    with the chamber volumes of the truth; the frame's compliance, not in it, lowers the
    machine's resonance from this to 5-6 Hz)."""
    hp = setup.params.hydraulics
    cyl = hp.cylinder
    v_a, v_b = chamber_volumes(np.float64(x_m), cyl)
    a_a = cyl.piston_area_m2
    a_b = cyl.area_ratio * a_a
    k_h = hp.bulk_modulus_pa * (a_a * a_a / float(v_a) + a_b * a_b / float(v_b))
    return k_h, math.sqrt(k_h / m_eq_kg)


class CrossPortLeak(Controller):
    """Velocity feed-forward with dynamic pressure feedback: an electronic cross-port leak.

    V_d = V_ff - K_L (dp - dp_lp), dp_lp a first-order low-pass of the measured dp with time
    constant 1/omega_h, so the feedback passes the boom's resonance and not the ramps (the
    damping literature's "high-pass pressure feedback").

    Tuning rule (Merritt's damping of a valve-cylinder drive by a leak K_ce across the
    piston): zeta = K_ce sqrt(k_h m_eq) / (2 A_A^2), so K_ce = 2 zeta A_A^2 / sqrt(k_h m_eq)
    [m^3/(s Pa)] for ``zeta`` 0.5, at the design point (:data:`DESIGN_M_EQ_KG`,
    :data:`DESIGN_EXTENSION_M`); the pump delivers it as K_L = K_ce / n [m^3/rev per Pa].
    On the nominal circuit that is 0.0062 V_max/bar (the predictive controller's own
    pressure feedback uses 0.015) and a 19 ms low-pass.
    """

    name = "cross-port-leak"
    zeta = 0.5

    def start(self, setup: ControllerSetup) -> None:
        super().start(setup)
        hp = setup.params.hydraulics
        k_h, omega = hydraulic_resonance(setup, DESIGN_M_EQ_KG, DESIGN_EXTENSION_M)
        a_a = hp.cylinder.piston_area_m2
        k_ce = 2.0 * self.zeta * a_a * a_a / math.sqrt(k_h * DESIGN_M_EQ_KG)
        self.gain_m3_per_pa = k_ce / hp.pump.speed_rev_s
        self.lp_s = 1.0 / omega
        self.dp_lp = None

    def command_m3(self, s: ControlInputs) -> np.ndarray:
        dp = s.dp_meas_pa
        if self.dp_lp is None:
            self.dp_lp = dp.copy()
        dp_ac = dp - self.dp_lp
        self.dp_lp = self.dp_lp + self.setup.period_s / self.lp_s * dp_ac
        ff = feedforward_m3(s.joystick, self.setup)
        cmd = ff - self.gain_m3_per_pa * dp_ac
        # lowering only, and never past zero: the leak damps, it does not lift
        return np.where(ff < 0.0, np.minimum(cmd, 0.0), ff)


class PressurePI(Controller):
    """Velocity feed-forward with a PI on dp that holds it above a set point while lowering.

    e = dp_set - dp; while lowering, V_d = V_ff + min(Kp e + I, -V_ff), the integral I kept
    in [0, -V_ff] (anti-windup: it can take back the lowering command, never reverse it).

    Tuning rule (a practitioner's, from the circuit's numbers): the set point is the margin
    a loaded lowering keeps, ``dp_set`` 10 bar (the practitioner's dp alarm threshold); Kp
    takes back the whole lowering command over a ``band`` of 20 bar below it, Kp = V_max /
    band; the integral time is four periods of the boom's resonance (omega_h at the design
    point), T_i = 4 x 2 pi / omega_h, so the integral acts below the ringing and does not
    feed it.
    """

    name = "pressure-pi"
    dp_set_pa = 10.0e5
    band_pa = 20.0e5

    def start(self, setup: ControllerSetup) -> None:
        super().start(setup)
        _, omega = hydraulic_resonance(setup, DESIGN_M_EQ_KG, DESIGN_EXTENSION_M)
        self.kp_m3_per_pa = setup.displacement_max_m3 / self.band_pa
        self.ti_s = 4.0 * 2.0 * math.pi / omega
        self.integral = np.zeros(setup.n_machines)

    def command_m3(self, s: ControlInputs) -> np.ndarray:
        ff = feedforward_m3(s.joystick, self.setup)
        e = self.dp_set_pa - s.dp_meas_pa
        lowering = ff < 0.0
        room = np.where(lowering, -ff, 0.0)  # what the correction may take back
        step = self.kp_m3_per_pa * self.setup.period_s / self.ti_s * e
        self.integral = np.minimum(np.maximum(self.integral + step, 0.0), room)
        correction = np.minimum(np.maximum(self.kp_m3_per_pa * e + self.integral, 0.0), room)
        return np.where(lowering, ff + correction, ff)


class DpSlope(Controller):
    """Velocity feed-forward backed off on the measured dp's slope: the practitioner's slope
    alarm (``practitioner.slope_*``, scored in docs/observer.md) made a governor.

    dp_ext = dp + h d(dp)/dt, the derivative a backward difference low-passed with time
    constant tau_f; while lowering, V_d = V_ff (1 - clip((margin - dp_ext) / band, 0, 1)):
    the lowering command is taken back in proportion to how far the extrapolated dp falls
    below the margin.

    Tuning rule: h covers the loop's dead time, what the pump needs to act on a command
    plus a sample and the filter, h = tau_p + T + tau_f = 45 ms (the slope alarm's 50 ms,
    which is kept); tau_f and the margin are the alarm's (10 ms, 3 bar); the band, 20 bar,
    is the PI's: the whole command is taken back 20 bar below the margin.
    """

    name = "dp-slope"
    band_pa = 20.0e5

    def start(self, setup: ControllerSetup) -> None:
        super().start(setup)
        pp = setup.params.practitioner
        self.horizon_s = pp.slope_horizon_s
        self.filter_s = pp.slope_filter_s
        self.margin_pa = pp.slope_margin_pa
        self.last = None
        self.slope = np.zeros(setup.n_machines)

    def command_m3(self, s: ControlInputs) -> np.ndarray:
        dp, T = s.dp_meas_pa, self.setup.period_s
        if self.last is None:
            self.last = dp.copy()
        raw = (dp - self.last) / T
        self.last = dp.copy()
        self.slope = self.slope + T / (self.filter_s + T) * (raw - self.slope)
        dp_ext = dp + self.horizon_s * self.slope
        ff = feedforward_m3(s.joystick, self.setup)
        back = np.minimum(np.maximum((self.margin_pa - dp_ext) / self.band_pa, 0.0), 1.0)
        return np.where(ff < 0.0, ff * (1.0 - back), ff)
