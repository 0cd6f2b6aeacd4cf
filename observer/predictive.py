"""The predictive pump-mode observer (paper Eq. 17-23), streaming and batch.

At each sample k (period T) with measured y(k) = (V, p_A, p_B), the applied input u(k) = V_d(k)
and the known future inputs u(k+1..k+n-1) (the operator reference is delayed by the horizon):

.. math::

    \\tilde F_L(k) = C_d (y(k) - C \\hat x(k)),\\quad C_d = (0, A_p, -\\alpha A_p)
    \\qquad \\text{(Eq. 21-22)}

    \\hat F_L(k+1) = K_p \\tilde F_L(k) + K_I (T \\sum_{j \\le k} \\tilde F_L(j)
                    - \\tfrac{T}{2} \\tilde F_L(k))  \\qquad \\text{(Eq. 23, bilinear integral)}

    \\hat x(k+1) = (A - L C) \\hat x(k) + L y(k) + B (u(k), \\hat F_L)  \\qquad \\text{(Eq. 19)}

    \\bar x(k+n) = A^{n-1} \\hat x(k+1) + \\sum_{i=1}^{n-1} A^{n-i-1} B (u(k+i), \\hat F_L)
    \\qquad \\text{(Eq. 20)}

Eq. 20 is precomputed as one matrix: ``x_bar = P @ concat(x_hat(k+1), u(k+1..k+n-1), F_hat)``.
The load force is held constant over the horizon (paper). Eq. 19 uses x_hat(k) on its
right-hand side (DESIGN section 5). Observer gains L place the discrete poles of A - LC around
40 Hz (z = exp(-2 pi f T)); the design refuses a spectral radius >= 1.

Optionally (``scheduled``) the model is scheduled on the measured cylinder position: the
caller supplies the boom kinematics as a :class:`KinematicSchedule` (numbers only; this package
never imports the machine), from which the payload follows from the load estimate and
m_eq(phi, payload) picks the model from a precomputed bank (the paper's suggested remedy,
"considering boom kinematics").

The observer sees only measured outputs and known inputs, never truth states.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydraulics.circuit import HydraulicParams
from hydraulics.parameters import Parameters, flag, param, whole
from observer.linear_model import TABLE1_M_EQ_KG, LinearModel
from observer.pole_placement import observer_gain


class ObserverDesignError(ValueError):
    """The observer cannot be built as asked (unstable design, bad shapes)."""


@dataclass(frozen=True)
class ObserverParams(Parameters):
    sample_time_s: float = param(0.005, "s", "paper: T = 5 ms", gt=0.0, le=0.1)
    horizon_steps: int = whole(
        10,
        "samples",
        "chosen (docs/observer.md): n = 10, 50 ms; the paper's n = 6 (30 ms) gives leads near "
        "25 ms on this truth; inputs beyond control.reference_delay_s are held at the last "
        "known one",
        ge=1,
        le=100,
    )
    pole_low_hz: float = param(
        36.0, "Hz", "paper: observer poles around 40 Hz (DESIGN 6: 36-44)", gt=0.0
    )
    pole_high_hz: float = param(44.0, "Hz", "paper: observer poles around 40 Hz (DESIGN 6)", gt=0.0)
    load_kp: float = param(0.5, "-", "DESIGN section 6: PI gain Kp 0.5", ge=0.0, le=10.0)
    load_ki_per_s: float = param(
        10.0, "1/s", "DESIGN section 6: PI gain KI 10 1/s", ge=0.0, le=1000.0
    )
    alarm_margin_pa: float = param(
        3.0e5,
        "Pa",
        "chosen (docs/observer.md trade-off): alarm when the prediction comes within this of "
        "crossing",
        ge=0.0,
        le=50e5,
    )
    alarm_arm_pa: float = param(
        2.0e5,
        "Pa",
        "alarm armed only while |measured dp| exceeds this (the scoring hysteresis)",
        ge=0.0,
        le=50e5,
    )
    alarm_release_pa: float = param(
        2.0e5,
        "Pa",
        "assumed, typical: hysteresis of the alarm's level (about one prediction-noise sigma "
        "of realistic sensors, observer.alarms.prediction_sigma_pa: 2.1-2.5 bar)",
        ge=0.0,
        le=50e5,
    )
    alarm_hold_s: float = param(
        0.05,
        "s",
        "chosen (docs/observer.md): least duration of an alarm episode, the horizon (an "
        "operator display or a controller needs a stable flag; it ends at the crossing)",
        ge=0.0,
        le=1.0,
    )
    alarm_noise_z: float = param(
        2.0,
        "sigma",
        "chosen (docs/observer.md): the prediction must come this many of its noise sigmas "
        "past the margin before the alarm starts (0 = the plain alarm)",
        ge=0.0,
        le=10.0,
    )
    m_eq_kg: float = param(
        TABLE1_M_EQ_KG, "kg", "fixed model: Table 1's nominal m_eq (DESIGN section 5)", gt=0.0
    )
    viscous_n_s_m: float = param(
        0.0, "N s/m", "c_v of the model; 0 = the circuit's viscous seal friction", ge=0.0
    )
    charge_side: bool = flag(
        True,
        "1 = the low-pressure side includes the charge accumulator (its POCV is "
        "open in Fig. 1): B while dp >= 0, A while dp < 0; 0 = the paper's closed lines",
    )
    coulomb_friction: bool = flag(
        True,
        "1 = the model carries the seal's Coulomb force at the estimated velocity "
        "(beyond the paper's viscous-only Eq. 3)",
    )
    scheduled: bool = flag(
        False, "1 = schedule m_eq on measured position and estimated payload (paper's remedy)"
    )
    anti_windup: bool = flag(
        True,
        "1 = the load estimator (Eq. 23) integrates only what the model can explain: not on "
        "an end stop (measured position), not past the machine's load range (clamping); 0 = "
        "the paper's Eq. 23 always",
    )
    end_stop_margin_m: float = param(
        0.003,
        "m",
        "assumed, typical: the measured position this close to either end of the stroke is "
        "on the stop (6 sigma of the realistic sensors' 0.5 mm; 15 ms of full-speed travel)",
        ge=0.0,
        le=0.05,
    )
    load_min_n: float = param(
        0.0,
        "N",
        "assumed (this machine): the boom's weight only ever pushes the cylinders in, so a "
        "load estimate below 0 is a force the model cannot explain; the upper bound is the "
        "most the circuit can hold, A_p (p_relief - alpha p_charge)",
        ge=-1e6,
        le=1e6,
    )

    @property
    def horizon_n(self) -> int:
        return self.horizon_steps

    @property
    def horizon_s(self) -> float:
        return self.horizon_n * self.sample_time_s


@dataclass(frozen=True)
class KinematicSchedule:
    """Boom kinematics as numbers: over cylinder extension x, the loads are affine in payload.

    F_L(x, m) = load0_n(x) + m * load_per_kg_n(x); m_eq(x, m) = m_eq0_kg(x) + m * m_eq_per_kg(x)
    (payload welded at a fixed point in the bucket, so both are exactly affine in its mass).
    """

    extension_m: np.ndarray
    load0_n: np.ndarray
    load_per_kg_n: np.ndarray
    m_eq0_kg: np.ndarray
    m_eq_per_kg: np.ndarray
    payload_max_kg: float

    def m_eq_kg(self, x_m: float, load_force_n: float) -> float:
        x = self.extension_m
        f0 = np.interp(x_m, x, self.load0_n)
        f1 = np.interp(x_m, x, self.load_per_kg_n)
        payload = min(max((load_force_n - f0) / f1, 0.0), self.payload_max_kg)
        return float(
            np.interp(x_m, x, self.m_eq0_kg) + payload * np.interp(x_m, x, self.m_eq_per_kg)
        )

    def m_eq_kg_fast(self, x_m: float, load_force_n: float) -> float:
        """:meth:`m_eq_kg` on plain floats (same bits: :func:`interp_scalar` is np.interp's
        arithmetic)."""
        tables = self.__dict__.get("_tables")
        if tables is None:
            tables = tuple(
                np.asarray(a, dtype=float).tolist()
                for a in (
                    self.extension_m,
                    self.load0_n,
                    self.load_per_kg_n,
                    self.m_eq0_kg,
                    self.m_eq_per_kg,
                )
            )
            object.__setattr__(self, "_tables", tables)
        x, l0, l1, m0, m1 = tables
        j = bisect_right(x, x_m) - 1
        return scheduled_m_eq(x_m, load_force_n, j, x, l0, l1, m0, m1, self.payload_max_kg)


def make_schedule_kernels(jit: Any = None) -> tuple[Any, Any, Any]:
    """The scheduled observer's pick on floats, compiled by ``jit`` when given: one source for
    the streaming observer and the run loop's compiled sample (:func:`observer.batched.
    pick_design`). Returns (interp, m_eq, nearest)."""
    wrap = jit if jit is not None else (lambda f: f)

    @wrap
    def interp(x, xp, fp, j):
        """``np.interp(x, xp, fp)`` for one float, given ``j = bisect_right(xp, x) - 1``; the
        same branches and expressions as numpy's compiled loop, hence the same bits."""
        if j < 0:
            return fp[0]
        if j >= len(xp) - 1 or xp[j] == x:
            return fp[j]
        slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
        return slope * (x - xp[j]) + fp[j]

    @wrap
    def m_eq(x_m, load_n, j, x, l0, l1, m0, m1, payload_max_kg):
        """m_eq at extension ``x_m`` with the payload the load estimate implies (the tables
        of :class:`KinematicSchedule`; ``j`` as for ``interp``)."""
        f0 = interp(x_m, x, l0, j)
        f1 = interp(x_m, x, l1, j)
        payload = min(max((load_n - f0) / f1, 0.0), payload_max_kg)
        return interp(x_m, x, m0, j) + payload * interp(x_m, x, m1, j)

    @wrap
    def nearest(grid, value):
        """Index of the grid point nearest ``value`` (the first of a tie)."""
        best, i = abs(grid[0] - value), 0
        for j in range(1, len(grid)):
            dist = abs(grid[j] - value)
            if dist < best:
                best, i = dist, j
        return i

    return interp, m_eq, nearest


interp_scalar, scheduled_m_eq, nearest_index = make_schedule_kernels()


@dataclass(frozen=True)
class ObserverDesign:
    """One discrete model with its observer gain and the precomputed Eq. 20 predictor."""

    m_eq_kg: float
    A: np.ndarray  # (4, 4)
    B: np.ndarray  # (4, 2): columns V_d and F_L
    C: np.ndarray  # (3, 4)
    L: np.ndarray  # (4, 3)
    A_LC: np.ndarray  # A - L C
    predictor: np.ndarray  # (4, 4 + (n - 1) + 1)
    poles: np.ndarray  # eig(A - L C)

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.poles)))


def observer_pole_targets(params: ObserverParams) -> np.ndarray:
    """Four distinct discrete poles z = exp(-2 pi f T), f spread over [low, high] Hz."""
    f = np.linspace(params.pole_low_hz, params.pole_high_hz, 4)
    return np.exp(-2.0 * math.pi * f * params.sample_time_s)


def design(
    hydraulics: HydraulicParams,
    params: ObserverParams,
    m_eq_kg: float,
    low_side_on_charge: str | None = None,
) -> ObserverDesign:
    """Discrete model (ZOH), L by pole placement, and the Eq. 20 predictor matrix."""
    c_v = params.viscous_n_s_m or hydraulics.friction.viscous_n_s_m
    lm = LinearModel.from_params(
        hydraulics, m_eq_kg, 0.0, c_v_n_s_m=c_v, low_side_on_charge=low_side_on_charge
    )
    dm = lm.discretise(params.sample_time_s)
    A, B, C = np.array(dm.A), np.array(dm.B), np.array(dm.C)
    targets = observer_pole_targets(params)
    # Place in scaled coordinates (V in V_max, v in 0.2 m/s, pressures in 100 bar): the raw
    # units differ by 1e12 and pole placement then returns gains with absurd cross-couplings.
    s_x = np.diag([hydraulics.pump.displacement_max_m3, 0.2, 1e7, 1e7])
    s_y = np.diag([hydraulics.pump.displacement_max_m3, 1e7, 1e7])
    a_s = np.linalg.solve(s_x, A @ s_x)
    c_s = np.linalg.solve(s_y, C @ s_x)
    try:
        l_s = observer_gain(a_s, c_s, targets)
    except ValueError as exc:
        raise ObserverDesignError(f"pole placement at {targets} failed: {exc}") from None
    L = s_x @ l_s @ np.linalg.inv(s_y)
    A_LC = A - L @ C
    poles = np.linalg.eigvals(A_LC)
    if np.max(np.abs(poles)) >= 1.0:
        raise ObserverDesignError(
            f"observer poles {poles} have spectral radius {np.max(np.abs(poles)):.4f} >= 1"
        )
    n = params.horizon_n
    powers = [np.linalg.matrix_power(A, j) for j in range(n)]
    # Columns: x_hat(k+1) | u(k+1) .. u(k+n-1) | F_hat (held over the horizon).
    blocks = [powers[n - 1]]
    load = np.zeros(4)
    for i in range(1, n):
        blocks.append((powers[n - i - 1] @ B[:, 0])[:, None])
        load += powers[n - i - 1] @ B[:, 1]
    blocks.append(load[:, None])
    return ObserverDesign(m_eq_kg, A, B, C, L, A_LC, np.hstack(blocks), poles)


_DESIGNS: dict[tuple, ObserverDesign] = {}


def cached_design(
    hydraulics: HydraulicParams,
    params: ObserverParams,
    m_eq_kg: float,
    low_side_on_charge: str | None = None,
) -> ObserverDesign:
    """:func:`design`, remembered: every run of a sweep builds the same observer banks."""
    key = (hydraulics, params, float(m_eq_kg), low_side_on_charge)
    hit = _DESIGNS.get(key)
    if hit is None:
        hit = design(hydraulics, params, m_eq_kg, low_side_on_charge)
        if len(_DESIGNS) > 512:
            _DESIGNS.clear()
        _DESIGNS[key] = hit
    return hit


# Layout of design_coefficients(): C (3x4), A - LC (4x4), L (4x3), B (4x2), then the row
# difference predictor[2] - predictor[3] (Eq. 20 for dp only: 4 state entries, n - 1 future
# inputs, the load), all row-major. The kernels read the matrices at these offsets.
COEF_C = 0
COEF_A_LC = COEF_C + 3 * 4
COEF_L = COEF_A_LC + 4 * 4
COEF_B = COEF_L + 4 * 3
COEF_PREDICTOR = COEF_B + 4 * 2
COEF_FIXED = COEF_PREDICTOR + 4 + 1  # all but the n - 1 future-input weights


def design_coefficients(d: ObserverDesign) -> tuple[float, ...]:
    """The matrices of one design as plain floats, in the layout :func:`observer_step` reads."""
    return tuple(
        np.concatenate(
            [
                d.C.ravel(),
                d.A_LC.ravel(),
                d.L.ravel(),
                d.B.ravel(),
                d.predictor[2] - d.predictor[3],
            ]
        ).tolist()
    )


def load_range_n(hydraulics: HydraulicParams, params: ObserverParams) -> tuple[float, float]:
    """The load forces the machine can physically carry, as the estimator's bounds:
    ``observer.load_min_n`` up to the most the circuit can hold against, the piston side at the
    relief setting with the rod side on charge pressure, A_p (p_relief - alpha p_charge)."""
    cyl = hydraulics.cylinder
    high = cyl.piston_area_m2 * (
        hydraulics.relief.setting_pa - cyl.area_ratio * hydraulics.charge.relief_setting_pa
    )
    return float(params.load_min_n), float(high)


# The relief valves pass a flow the linear model has no term for from a few roundings of
# their cracking corner below the setting (e^-5 of the rounding's flow).
RELIEF_CORNERS = 5.0


def relief_opening_pa(hydraulics: HydraulicParams) -> float:
    """The measured line pressure from which a relief valve passes oil to the charge line:
    its setting over the charge pressure, less RELIEF_CORNERS roundings of its corner."""
    rv = hydraulics.relief
    return rv.setting_pa + hydraulics.charge.relief_setting_pa - RELIEF_CORNERS * rv.smoothing_pa


def observer_gains(hydraulics: HydraulicParams, params: ObserverParams) -> tuple:
    """The scalars of :func:`observer_step`: C_d, the PI gains, T, the Coulomb model, and the
    anti-windup's limits (the measured position inside which the model holds, the load range,
    the line pressure below which no relief passes oil; infinite when ``params.anti_windup``
    is off)."""
    a_p = hydraulics.cylinder.piston_area_m2
    fr = hydraulics.friction
    if params.anti_windup:
        x_lo = params.end_stop_margin_m
        x_hi = hydraulics.cylinder.stroke_m - params.end_stop_margin_m
        f_lo, f_hi = load_range_n(hydraulics, params)
        p_open = relief_opening_pa(hydraulics)
    else:
        x_lo, x_hi, f_lo, f_hi, p_open = -math.inf, math.inf, -math.inf, math.inf, math.inf
    return (
        a_p,
        -hydraulics.cylinder.area_ratio * a_p,
        params.load_kp,
        params.load_ki_per_s,
        params.sample_time_s,
        fr.coulomb_n,
        fr.coulomb_velocity_mps,
        params.coulomb_friction,
        x_lo,
        x_hi,
        f_lo,
        f_hi,
        p_open,
    )


def input_correction(x0, x1, x2, x3, delta, k):
    """x_hat(k+1) + B[:, 0] delta: the estimate when the input applied at k differs by
    ``delta`` from the one the step was given (a governor changed it after the prediction).
    ``k``: :func:`design_coefficients`. Plain floats; compiled as it is for the run loop."""
    b = COEF_B  # B is 4 x 2, row-major: column 0 is the input V_d
    return x0 + k[b] * delta, x1 + k[b + 2] * delta, x2 + k[b + 4] * delta, x3 + k[b + 6] * delta


def rejected_futures(u_now, u_prev, held, ramped):
    """Fill ``held`` with u_now and ``ramped`` with u_now + (u_now - u_prev) (j + 1): the
    futures the paper rejects (the present input held, the last two extrapolated), which the
    score predicts beside the known one."""
    step_u = u_now - u_prev
    for j in range(held.shape[0]):
        held[j] = u_now
        ramped[j] = u_now + step_u * float(j + 1)


def make_observer_kernels(tanh, jit=None):
    """Eq. 19-23 as (observer_step, observer_predict, seal_load) over ``tanh``, compiled by
    ``jit`` when given: one source for the streaming observer (Python floats) and the run
    loop's compiled control sample over machines (:mod:`skidsteer.run.control_sample`), so both
    give the same bits."""
    wrap = jit if jit is not None else (lambda f: f)

    @wrap
    def seal_load(x1, load, g):
        """F_hat and the seal's Coulomb force at the estimated velocity x1 (when the model
        carries it, ``g[7]``): the load the step and the prediction see."""
        return load + g[5] * tanh(x1 / g[6]) if g[7] else load + 0.0

    def observer_step(x0, x1, x2, x3, integral, y0, y1, y2, u_now, k, g, x_m):
        """Eq. 19, 21-23 on plain floats. ``k``: :func:`design_coefficients` (a sequence of
        floats); ``g``: :func:`observer_gains`; ``x_m`` the measured cylinder position (NaN:
        none). Returns (x_hat(k+1) as four values, the new integral, F_hat).

        Anti-windup (conditional integration, ``g[8:12]``): on an end stop (``x_m`` outside
        (g[8], g[9])) the stop's reaction is a force the model has no term for, so the error
        of Eq. 21 is not attributed to the load: the integral is held and F_hat is its part
        alone. Where Eq. 23 would leave the load range [g[10], g[11]] the integral is held
        too and F_hat clipped to the range. A measured line pressure at or above g[12], where
        a relief valve passes oil the model has no term for, holds the integral as a stop
        does. On a stop the estimated velocity into it is set to 0 (the constraint the
        measured position shows). Inside all three, the step is the paper's arithmetic. (A
        saturated or limited pump needs no rule: the model's input is the measured
        displacement.)"""
        cd1, cd2, kp, ki, T, f_c, v_c, coulomb, x_lo, x_hi, f_lo, f_hi, p_open = g
        c, a, el, b = COEF_C, COEF_A_LC, COEF_L, COEF_B
        # y - C x for the pressures (rows 1, 2 of C): C_d has no V entry
        r1 = y1 - (k[c + 4] * x0 + k[c + 5] * x1 + k[c + 6] * x2 + k[c + 7] * x3)
        r2 = y2 - (k[c + 8] * x0 + k[c + 9] * x1 + k[c + 10] * x2 + k[c + 11] * x3)
        f_err = cd1 * r1 + cd2 * r2  # Eq. 21
        # on an end stop (NaN compares false: no position), or a relief passing oil
        if x_m <= x_lo or x_m >= x_hi or y1 >= p_open or y2 >= p_open:
            load = ki * (T * integral)
        else:
            held = integral
            integral = integral + f_err
            load = kp * f_err + ki * (T * integral - 0.5 * T * f_err)  # Eq. 23
            if load < f_lo or load > f_hi:
                integral = held
        if load < f_lo:
            load = f_lo + 0.0
        elif load > f_hi:
            load = f_hi + 0.0
        u1 = seal_load(x1, load, g)
        # Eq. 19, row by row: (A - LC) x + L y + B (u, F)
        n0 = (
            (k[a] * x0 + k[a + 1] * x1 + k[a + 2] * x2 + k[a + 3] * x3)
            + (k[el] * y0 + k[el + 1] * y1 + k[el + 2] * y2)
            + (k[b] * u_now + k[b + 1] * u1)
        )
        n1 = (
            (k[a + 4] * x0 + k[a + 5] * x1 + k[a + 6] * x2 + k[a + 7] * x3)
            + (k[el + 3] * y0 + k[el + 4] * y1 + k[el + 5] * y2)
            + (k[b + 2] * u_now + k[b + 3] * u1)
        )
        n2 = (
            (k[a + 8] * x0 + k[a + 9] * x1 + k[a + 10] * x2 + k[a + 11] * x3)
            + (k[el + 6] * y0 + k[el + 7] * y1 + k[el + 8] * y2)
            + (k[b + 4] * u_now + k[b + 5] * u1)
        )
        n3 = (
            (k[a + 12] * x0 + k[a + 13] * x1 + k[a + 14] * x2 + k[a + 15] * x3)
            + (k[el + 9] * y0 + k[el + 10] * y1 + k[el + 11] * y2)
            + (k[b + 6] * u_now + k[b + 7] * u1)
        )
        # On a stop the measured position says the piston cannot move into it: the estimate
        # is projected onto that constraint (the model has no stop to stop it).
        if x_m >= x_hi and n1 > 0.0:
            n1 = 0.0
        elif x_m <= x_lo and n1 < 0.0:
            n1 = 0.0
        return n0, n1, n2, n3, integral, load

    def observer_predict(x0, x1, x2, x3, future, load_total, k):
        """Eq. 20 for dp = p_A - p_B, ``future`` = u(k+1 .. k+n-1)."""
        p = COEF_PREDICTOR
        acc = k[p] * x0 + k[p + 1] * x1 + k[p + 2] * x2 + k[p + 3] * x3
        j = p + 4
        for u in future:
            acc = acc + k[j] * u
            j += 1
        return acc + k[j] * load_total

    return wrap(observer_step), wrap(observer_predict), seal_load


observer_step, observer_predict, seal_load = make_observer_kernels(math.tanh)


class PredictiveObserver:
    """Streaming form: one :meth:`update` per sample; see the module docstring for the maths."""

    def __init__(
        self,
        hydraulics: HydraulicParams,
        params: ObserverParams | None = None,
        schedule: KinematicSchedule | None = None,
    ) -> None:
        self.params = params or ObserverParams()
        self.hydraulics = hydraulics
        self.n = self.params.horizon_n
        self.T = self.params.sample_time_s
        a_p = hydraulics.cylinder.piston_area_m2
        self.C_d = np.array([0.0, a_p, -hydraulics.cylinder.area_ratio * a_p])  # Eq. 22
        self.schedule = schedule if self.params.scheduled else None
        if self.params.scheduled and schedule is None:
            raise ObserverDesignError("observer.scheduled=1 needs a KinematicSchedule")
        if self.schedule is None:
            grid = np.array([self.params.m_eq_kg])
        else:
            sch = self.schedule
            lo = float(np.min(sch.m_eq0_kg))
            hi = float(np.max(sch.m_eq0_kg + sch.payload_max_kg * sch.m_eq_per_kg))
            grid = np.geomspace(0.9 * lo, 1.1 * hi, 24)
        # One bank per low side: index 0 while dp >= 0 (B on charge), 1 while dp < 0.
        sides = ("b", "a") if self.params.charge_side else (None, None)
        self.banks = [
            [cached_design(hydraulics, self.params, float(m), side) for m in grid] for side in sides
        ]
        self.bank = self.banks[0]
        self._bank_log_m = np.log(grid)
        self._bank_log_list = self._bank_log_m.tolist()
        self.design = self.bank[len(self.bank) // 2]
        self._coefs = [[design_coefficients(d) for d in bank] for bank in self.banks]
        self._k = self._coefs[0][len(self.bank) // 2]
        self._gains = observer_gains(hydraulics, self.params)
        self._x = [0.0, 0.0, 0.0, 0.0]
        self.load_hat_n = 0.0
        self._integral = 0.0
        self._started = False

    # The estimate lives in plain floats (the streaming step is scalar arithmetic); x_hat is
    # its array view for callers.
    @property
    def x_hat(self) -> np.ndarray:
        return np.array(self._x)

    @x_hat.setter
    def x_hat(self, value: np.ndarray) -> None:
        v = np.asarray(value, dtype=float)
        if v.shape != (4,):
            raise ValueError(f"x_hat must have 4 entries, got shape {v.shape}")
        self._x = v.tolist()

    def reset(self, y: np.ndarray, load_force_n: float | None = None) -> None:
        """Start from the measurement: x_hat = (V, 0, p_A, p_B), F_hat from statics if None."""
        y = np.asarray(y, dtype=float)
        self._x = [float(y[0]), 0.0, float(y[1]), float(y[2])]
        self.load_hat_n = float(self.C_d @ y) if load_force_n is None else float(load_force_n)
        # Seed the integral so that Eq. 23 reproduces this estimate with zero error.
        ki = self.params.load_ki_per_s
        self._integral = self.load_hat_n / (ki * self.T) if ki > 0 else 0.0
        self._started = True

    def _pick(self, x_m: float | None, dp_pa: float) -> int:
        """Select bank (by the sign of the measured dp) and design; return the design index."""
        side = 0 if dp_pa >= 0.0 else 1
        self.bank = self.banks[side]
        i = 0
        if self.schedule is not None and x_m is not None:
            m_eq = self.schedule.m_eq_kg_fast(float(x_m), self.load_hat_n)
            i = nearest_index(self._bank_log_list, math.log(m_eq))
        self.design = self.bank[i]
        self._k = self._coefs[side][i]
        return i

    def update(
        self, y: np.ndarray, u_now: float, u_future: np.ndarray, x_m: float | None = None
    ) -> float:
        """Advance one sample; return the predicted dp(k+n) = p_A - p_B [Pa] (Eq. 20).

        ``y`` = measured (V, p_A, p_B) at k, ``u_now`` = V_d applied over [k, k+1),
        ``u_future`` = V_d at k+1 .. k+n-1 (length n - 1), ``x_m`` the measured cylinder
        position (the schedule's, and the anti-windup's end stops; None: not measured).
        """
        y0, y1, y2 = np.asarray(y, dtype=float).tolist()
        return self.update_floats(y0, y1, y2, float(u_now), self._future(u_future), x_m)

    def update_floats(
        self,
        y0: float,
        y1: float,
        y2: float,
        u_now: float,
        u_future: list[float],
        x_m: float | None = None,
    ) -> float:
        """:meth:`update` with the measurement and the inputs already as floats."""
        if not self._started:
            self.reset(np.array([y0, y1, y2]))
        self._pick(x_m, y1 - y2)
        x0, x1, x2, x3 = self._x
        x0, x1, x2, x3, self._integral, self.load_hat_n = observer_step(
            x0,
            x1,
            x2,
            x3,
            self._integral,
            y0,
            y1,
            y2,
            u_now,
            self._k,
            self._gains,
            math.nan if x_m is None else float(x_m),
        )
        self._x = [x0, x1, x2, x3]
        return self._predict(x0, x1, x2, x3, u_future)

    def _future(self, u_future) -> list[float]:
        future = np.asarray(u_future, dtype=float).ravel().tolist()
        if len(future) != self.n - 1:
            raise ValueError(f"u_future has {len(future)} inputs; the horizon needs {self.n - 1}")
        return future

    def coulomb_force_n(self) -> float:
        """The seal's Coulomb part at the estimated velocity (0 for the paper's viscous-only
        Eq. 3). Known from the machine like c_v, so the PI estimator need not chase it."""
        return seal_load(self._x[1], 0.0, self._gains)

    def _predict(self, x0: float, x1: float, x2: float, x3: float, future: list[float]) -> float:
        return observer_predict(
            x0, x1, x2, x3, future, seal_load(x1, self.load_hat_n, self._gains), self._k
        )

    def predict(self, u_future: np.ndarray) -> float:
        """dp at k+n from x_hat(k+1) and the inputs u(k+1..k+n-1) (Eq. 20)."""
        return self.predict_floats(self._future(u_future))

    def predict_floats(self, u_future: list[float]) -> float:
        """:meth:`predict` with the n - 1 inputs already a list of floats."""
        x0, x1, x2, x3 = self._x
        return self._predict(x0, x1, x2, x3, u_future)

    @property
    def dp_hat_pa(self) -> float:
        return self._x[2] - self._x[3]

    def apply_input(self, delta_m3: float) -> None:
        """The input applied this sample differs from the one :meth:`update` was given by
        ``delta_m3``: correct the estimate (:func:`input_correction`)."""
        x0, x1, x2, x3 = self._x
        self._x = list(input_correction(x0, x1, x2, x3, delta_m3, self._k))

    def baselines(self, u_now: float, u_prev: float) -> tuple[float, float]:
        """dp at k+n predicted for the rejected futures (:func:`rejected_futures`): the
        present input held, and the last two extrapolated."""
        held, ramped = np.empty(self.n - 1), np.empty(self.n - 1)
        rejected_futures(u_now, u_prev, held, ramped)
        return self.predict_floats(held.tolist()), self.predict_floats(ramped.tolist())


def alarm(dp_now_pa: float, dp_pred_pa: float, margin_pa: float, arm_pa: float = 0.0) -> bool:
    """A predicted crossing: the prediction has (nearly) the opposite sign of the present dp.

    Armed only while the measured dp is clearly on one side (|dp| >= ``arm_pa``): just after a
    crossing the prediction still carries the old side for a sample or two, and that is not a
    forecast of the next crossing.
    """
    if abs(dp_now_pa) < arm_pa:
        return False
    if dp_now_pa >= 0.0:
        return dp_pred_pa < margin_pa
    return dp_pred_pa > -margin_pa
