"""Velocity control of the lift: joystick -> velocity demand -> pump displacement command.

The cascade of the paper ("position/velocity control ... with the pump displacement feedback as
an inner loop"): the inner displacement loop is the pump model's first-order tau_p; this outer
level maps the operator's velocity demand to V_d. The baseline uses the quadrant I/IV mapping
of Eq. 1 (v = n V / A_p) in both directions, so a switch to quadrant III at the same V makes
the boom 1/alpha faster: that is the uncontrolled behaviour the paper shows in Fig. 3.

The operator's command reaches the controller through a reference delay of
``reference_delay_s`` (default: the observer horizon, 50 ms), so that the observer and the
predictive controller know the next inputs in advance (paper, "delay the present").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydraulics.circuit import HydraulicParams
from hydraulics.parameters import Parameters, flag, param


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

    def plan_m3(
        self,
        joystick_delayed: float,
        queued: list[float],
        load_n: float = 0.0,
        p_low_pa: float = 0.0,
    ) -> tuple[float, list[float]]:
        """The command planned for now and for the queued (known future) joystick values; called
        once per sample, with the reference delay line's contents, the observer's load estimate
        and the measured rod-side pressure (unused here)."""
        return self.planned_command_m3(joystick_delayed), self.planned_commands_m3(queued)

    def planned_rows(
        self, joystick: np.ndarray, n_ref: int, n_future: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`plan_m3` of a whole run at once, for a reference that only delays the
        joystick: ``joystick`` (n,) or (M, n) as read at the control samples, ``n_ref`` the
        delay in samples. Returns the command planned at each sample (n, M) and the known
        future the observer is told (n, M, n_future): as the delay line and :meth:`plan_m3`
        give them sample by sample (the same floats; M = 1 for one joystick shared by all)."""
        j = np.atleast_2d(np.asarray(joystick, dtype=float))
        m, n = j.shape
        k, v = self._disp_per_velocity, self.velocity_max_mps
        vmax = self.params.pump.displacement_max_m3
        # the delay line starts full of zeros: its output at sample i is joystick i - n_ref
        held = np.concatenate([np.zeros((m, n_ref)), j], axis=1)
        plan = np.minimum(np.maximum(k * (held * v), -vmax), vmax)
        now = np.ascontiguousarray(plan[:, :n].T)
        # future m of sample i: queued value m (i + 1 + m), the last queued one beyond it
        offsets = 1 + np.minimum(np.arange(n_future), n_ref - 1) if n_ref else np.zeros(n_future)
        idx = np.arange(n)[:, None] + offsets[None, :].astype(np.intp)
        future = np.ascontiguousarray(plan[:, idx].transpose(1, 0, 2))
        return now, future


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
    dwell_s: float = param(
        0.0,
        "s",
        "chosen: least time in the quadrant-III mapping before returning (0: none; a dwell "
        "makes the return a step that excites the resonance)",
        ge=0.0,
        le=5.0,
    )
    gravity_mps2: float = param(
        1.2,
        "m/s^2",
        "F_L / m_eq of the raised boom (machine: 1.19-1.25 for 0-150 kg near the top, more "
        "lower down); the acceleration limit takes m_eq = F_hat / this",
        gt=0.0,
        le=20.0,
    )
    accel_floor_pa: float = param(
        1.0e5,
        "Pa",
        "chosen (robustness sweep): the plan's lowering acceleration is what gravity gives "
        "with dp held at this (F_hat less nominal seal friction and the rod-side push)",
        ge=0.0,
        le=50e5,
    )
    accel_min_mps2: float = param(
        0.05,
        "m/s^2",
        "chosen: least lowering acceleration the limit allows (the III mapping takes over)",
        ge=0.0,
        le=10.0,
    )
    scale_down_s: float = param(
        0.1,
        "s",
        "chosen (robustness sweep): while the prediction is below the guard the acceleration "
        "limit is scaled down, from 1 to 0 in this time",
        gt=0.0,
        le=10.0,
    )
    scale_up_s: float = param(
        0.1, "s", "chosen: and back up, 0 to 1, in this time otherwise", gt=0.0, le=10.0
    )
    shaper_s: float = param(
        0.045,
        "s",
        "chosen: half spacing of the zero-phase ZV shaper on the known reference (T_n / 4 of "
        "the 5-6 Hz boom resonance); at most the reference delay; 0 = off",
        ge=0.0,
        le=0.5,
    )
    pitch_shaper_s: float = param(
        0.0,
        "s",
        "chosen: off (0), so that a ramp keeps its 0.1 s lag; 0.265 = T_p / 2 of the frame's "
        "pitch mode on its tyres at 160 kg (1.88 Hz; 2.17-1.30 Hz over 0-840 kg, "
        "benchmarks/frame_modes.py) keeps steps, reversals and restarts in quadrant IV at "
        "about 0.13 s more lag: the spacing of a ZV shaper's halves, as much ahead as the "
        "reference delay leaves",
        ge=0.0,
        le=1.0,
    )
    cushion_mps2: float = param(
        0.5,
        "m/s^2",
        "chosen: the software end cushion's deceleration into either end of the stroke, "
        "below what gravity gives the empty boom near the top (0.52 m/s^2), so a lift ends on "
        "its stop without the pump pulling; 0 = off",
        ge=0.0,
        le=20.0,
    )
    cushion_margin_m: float = param(
        0.003,
        "m",
        "assumed, typical (as observer.end_stop_margin_m): where the cushion has brought the "
        "motion to rest, this short of each end",
        ge=0.0,
        le=0.05,
    )
    pump_lead: bool = flag(
        True, "1 = invert the pump's first-order lag tau_p with the next planned value"
    )
    damping_per_bar: float = param(
        0.015,
        "V_max/bar",
        "chosen (robustness sweep): dynamic pressure feedback, V_d -= this x (dp - its "
        "low-pass), an electronic cross-port leak that damps the boom resonance",
        ge=0.0,
        le=1.0,
    )
    damping_lp_s: float = param(
        0.02,
        "s",
        "chosen: time constant of the low-pass taken off dp (the feedback passes 5 Hz, not "
        "the ramps)",
        gt=0.0,
        le=10.0,
    )


# A predictive controller's state, one row per machine (the layout of its kernels).
PC_MODE_III = 0  # 1.0 while in the quadrant-III mapping
PC_MODE_TIME = 1  # time in the present mapping [s]
PC_LIMITED = 2  # the last acceleration-limited command [m^3/rev]
PC_SCALE = 3  # the acceleration limit's scale, 0..1
PC_DP_LP = 4  # the low-pass of the measured dp [Pa]
PC_STARTED = 5  # 1.0 once the low-pass holds a value
PC_X_M = 6  # the measured cylinder position at this sample [m] (NaN: none)
PC_STATE = 7


def predictive_plan(u_delayed, queued, load_n, p_low_pa, st, hist, hist_pos, c, base, seq, out):
    """The plan over the known reference (:class:`PredictiveVelocityController`, steps 1, 2
    and 4): acceleration limit, zero-phase ZV shaper (half at k - d, half at k + d; with the
    pitch shaper each half again split, at - late and + early), pump lag inverted, the III
    mapping when in it. ``queued`` (m,) the delay line's contents oldest first; ``st`` the
    machine's state row (``PC_*``); ``hist`` its ring of the last d + late limited commands,
    oldest at ``hist_pos``; ``c``: :func:`predictive_constants`; ``base`` (m + 1,),
    ``seq`` (m + 2 + 2 d,) scratch; ``out`` (m + 1,) the command now, then the queued ones.
    Plain Python on floats, compiled as it is by :mod:`skidsteer.run.control_sample`."""
    per_v, v_max, vmax, alpha, f_c, c_v, g, a_p, acc_min, T, a, d_f = c[:12]
    floor, d = c[12], int(d_f)
    late, early = int(c[20]), int(c[21])  # the pitch shaper's impulses: k - late, k + early
    h = hist.shape[0]  # the limited commands kept: d + late
    m = queued.shape[0]
    # 0. the end cushion: towards an end of the stroke no faster than stops at its margin
    x_m, cushion, x_lo, x_hi = st[PC_X_M], c[22], c[23], c[24]
    up = down = vmax
    if x_m == x_m:  # measured (NaN: not)
        up = per_v * math.sqrt(2.0 * cushion * max(x_hi - x_m, 0.0))
        down = per_v * math.sqrt(2.0 * cushion * max(x_m - x_lo, 0.0))
    for j in range(m + 1):
        u = u_delayed if j == 0 else queued[j - 1]
        base[j] = min(max(per_v * (u * v_max), -min(vmax, down)), min(vmax, up))
    # 1. lowering faster only as fast as gravity can give (less friction and the hold)
    hold_n = a_p * (floor + (1.0 - alpha) * p_low_pa)
    mass_kg = max(load_n, 1.0) / g
    prev = st[PC_LIMITED]
    for j in range(m + 1):
        b = base[j]
        if b < prev and b < 0.0:
            speed = max(-prev, 0.0) / per_v
            acc = (load_n - f_c - c_v * speed - hold_n) / mass_kg
            acc = max(acc * st[PC_SCALE], acc_min)
            b = max(b, min(prev, 0.0) - acc * per_v * T)
        base[j] = b
        prev = b
    st[PC_LIMITED] = base[0]
    # 2. the shaper over [the last h limited commands, the limited plan, its last value held]
    n_seq = m + 2 + 2 * h
    for j in range(h):
        seq[j] = hist[(hist_pos + j) % h]
    for j in range(m + 1):
        seq[h + j] = base[j]
    for j in range(h + m + 1, n_seq):
        seq[j] = seq[h + m]
    if h:
        hist[hist_pos] = base[0]  # the oldest gives way
    mode_iii = st[PC_MODE_III] != 0.0
    for j in range(m + 1):
        if late + early == 0:
            now = 0.5 * (seq[j + h - d] + seq[j + h + d])
            nxt = 0.5 * (seq[j + 1 + h - d] + seq[j + 1 + h + d])
        else:  # the boom's ZV pair convolved with the pitch's: four quarters
            r = j + h
            now = 0.25 * (
                seq[r - d - late] + seq[r + d - late] + seq[r - d + early] + seq[r + d + early]
            )
            r = r + 1
            nxt = 0.25 * (
                seq[r - d - late] + seq[r + d - late] + seq[r - d + early] + seq[r + d + early]
            )
        # the cushion again on the shaped plan: the shaper's delay must not carry it past
        now = min(max(now, -down), up)
        nxt = min(max(nxt, -down), up)
        cmd = min(max((nxt - a * now) / (1.0 - a), -vmax), vmax)
        out[j] = alpha * cmd if cmd < 0.0 and mode_iii else cmd


def predictive_govern(planned_m3, dp_meas_pa, dp_plan_pa, st, c):
    """The command to apply now, given the observer's prediction of the plan
    (:class:`PredictiveVelocityController`, steps 2-4); updates the state row ``st``."""
    vmax, alpha, T = c[2], c[3], c[9]
    guard, switch, dwell, down, up, damping, lp = c[13:20]
    if st[PC_STARTED] == 0.0:
        st[PC_DP_LP] = dp_meas_pa
        st[PC_STARTED] = 1.0
    dp_ac = dp_meas_pa - st[PC_DP_LP]
    st[PC_DP_LP] += T / lp * dp_ac
    st[PC_MODE_TIME] += T
    out = planned_m3
    if planned_m3 >= 0.0:
        st[PC_MODE_III] = 0.0
    elif st[PC_MODE_III] == 0.0:
        if dp_plan_pa < guard and dp_plan_pa < dp_meas_pa:
            # Speeding up as planned would take dp below the guard: ask gravity for less.
            st[PC_SCALE] = max(0.0, st[PC_SCALE] - T / down)
        else:
            st[PC_SCALE] = min(1.0, st[PC_SCALE] + T / up)
        if dp_plan_pa < -switch and dp_meas_pa < guard:
            # Quadrant III is coming anyway: take its mapping now, the pump lags tau_p.
            st[PC_MODE_III] = 1.0
            st[PC_MODE_TIME] = 0.0
            out = alpha * planned_m3
    elif st[PC_MODE_TIME] >= dwell and dp_meas_pa > guard and dp_plan_pa > guard:
        st[PC_MODE_III] = 0.0
        st[PC_MODE_TIME] = 0.0
        out = planned_m3 / alpha
    return min(max(out - damping * vmax * dp_ac / 1e5, -vmax), vmax)


class PredictiveVelocityController(BaselineVelocityController):
    """Four-quadrant velocity control on the observer's prediction (docs/control.md).

    1. Acceleration the load can give: while lowering, the plan's speed may grow only at
       a_max = (F_hat - F_c - c_v v - A_p (floor + (1 - alpha) p_B)) / m_eq, m_eq = F_hat / g,
       scaled down while the prediction of the plan says dp falls below ``guard_pa``.
    2. Feed-forward over the horizon: the reference is known ``reference_delay_s`` ahead; a
       zero-phase ZV shaper keeps the 5-6 Hz resonance out of the plan without delaying it,
       and the pump's lag tau_p is inverted with the next planned value. With
       ``pitch_shaper_s`` set, a second ZV shaper (halves that far apart, as much of the
       spacing ahead as the reference delay leaves) keeps the frame's pitch mode on its tyres
       out too: the two convolved are four quarters.
    3. Dynamic pressure feedback (``damping_per_bar``) damps what the shaper cannot cancel
       (breakaway, model errors).
    4. If the prediction still crosses (by more than ``switch_pa``), the Eq. 1 mapping of III,
       V_d = alpha A_p v_d / n, is taken before the switch, so the velocity stays continuous
       instead of jumping by 1/alpha; left once measured and predicted dp are back above
       ``guard_pa`` (after ``dwell_s``).

    The steps are :func:`predictive_plan` and :func:`predictive_govern`, on one machine's
    state here (Python floats) and compiled over machines in the run loop's control sample.
    """

    name = "predictive"

    def __init__(
        self,
        params: HydraulicParams,
        control: ControlParams,
        predictive: PredictiveControlParams | None = None,
    ) -> None:
        super().__init__(params, control)
        self.predictive = pc = predictive or PredictiveControlParams()
        self.alpha = params.cylinder.area_ratio
        self.shaper_samples = samples(pc.shaper_s, control.period_s)
        pitch = samples(pc.pitch_shaper_s, control.period_s)
        # ahead: what the reference delay leaves past the boom's half-spacing and the sample
        # the pump lead reads; never more ahead than behind
        ahead = samples(control.reference_delay_s, control.period_s) - self.shaper_samples - 1
        self.pitch_early = min(max(ahead, 0), pitch // 2)
        self.pitch_late = pitch - self.pitch_early
        self.history_samples = self.shaper_samples + self.pitch_late
        self.constants = predictive_constants(self)
        self.state = np.zeros(PC_STATE)
        self.state[PC_SCALE] = 1.0
        self.state[PC_X_M] = math.nan
        self._hist = np.zeros(self.history_samples)
        self._hist_pos = 0

    def plan_m3(
        self,
        joystick_delayed: float,
        queued: list[float],
        load_n: float = 0.0,
        p_low_pa: float = 0.0,
        x_m: float = math.nan,
    ) -> tuple[float, list[float]]:
        """:func:`predictive_plan` of one sample (``x_m`` the measured cylinder position, NaN:
        none): the command now and the queued ones."""
        m, d = len(queued), self.history_samples
        out = np.empty(m + 1)
        self.state[PC_X_M] = x_m
        predictive_plan(
            joystick_delayed,
            np.array(queued, dtype=float),
            load_n,
            p_low_pa,
            self.state,
            self._hist,
            self._hist_pos,
            self.constants,
            np.empty(m + 1),
            np.empty(m + 2 + 2 * d),
            out,
        )
        if d:
            self._hist_pos = (self._hist_pos + 1) % d
        return float(out[0]), out[1:].tolist()

    def govern_m3(self, planned_m3: float, dp_meas_pa: float, dp_plan_pa: float) -> float:
        """:func:`predictive_govern`: the command to apply now."""
        return float(
            predictive_govern(planned_m3, dp_meas_pa, dp_plan_pa, self.state, self.constants)
        )


def predictive_constants(ctl: PredictiveVelocityController) -> tuple[float, ...]:
    """The numbers :func:`predictive_plan` and :func:`predictive_govern` read, in their order."""
    pc, hp, cp = ctl.predictive, ctl.params, ctl.control
    lead = math.exp(-cp.period_s / hp.pump.tau_s) if pc.pump_lead else 0.0
    return (
        ctl._disp_per_velocity,
        ctl.velocity_max_mps,
        hp.pump.displacement_max_m3,
        ctl.alpha,
        hp.friction.coulomb_n,
        hp.friction.viscous_n_s_m,
        pc.gravity_mps2,
        hp.cylinder.piston_area_m2,
        pc.accel_min_mps2,
        cp.period_s,
        lead,
        float(ctl.shaper_samples),
        pc.accel_floor_pa,
        pc.guard_pa,
        pc.switch_pa,
        pc.dwell_s,
        pc.scale_down_s,
        pc.scale_up_s,
        pc.damping_per_bar,
        pc.damping_lp_s,
        float(ctl.pitch_late),
        float(ctl.pitch_early),
        pc.cushion_mps2 if pc.cushion_mps2 > 0.0 else math.inf,
        pc.cushion_margin_m,
        hp.cylinder.stroke_m - pc.cushion_margin_m,
    )
