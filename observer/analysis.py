"""Analysis of the linear model: Table 1 poles, the Fig. 5 band, and the Eq. 24-25 robustness.

Frequency response (paper Fig. 5: "the pressure frequency response with respect to pump flow
rate considering model uncertainty"). G_p(s) = dp / V_d (Eq. 16) has units Pa/(m^3/rev), so a
"crossover of the magnitude ratio" exists only after choosing a reference. Here the response is
taken per pump flow Q = n V_d and measured against a reference hydraulic impedance Z_ref:

    M(j w) = G_p(j w) / (n Z_ref) * exp(-j w T_s),   crossover: |M(j w_c)| = 1,

with Z_ref = 1 bar/(L/min) = 6e9 Pa s/m^3 by default, i.e. Fig. 5 read as plotted in bar per
L/min (the nomenclature's rev/min and cc/rev make L/min the paper's natural flow unit). This is
a unit choice, not physics; it is the one under which the Table 1 set reproduces the paper's
upper end (73 rad/s, 173 deg, 0.041 s) once the T_s = 5 ms sample delay is counted (DESIGN
section 5). Well above the resonance and the pump corner
|M| ~ (1/C_HA + alpha/C_HB) / (Z_ref tau_p w^2), so w_c moves with about sqrt(K_oil) and,
through the nearby resonance, with m_eq. The crossover taken is the highest
frequency at which |M| falls through 1; the phase lag there, phi_c = -arg M(j w_c) (unwrapped
from low frequency), gives the equivalent delay phi_c / w_c (paper: "corresponds to a time
delay of 0.041 to 0.069 seconds").

Robustness (Eq. 24-25) is evaluated in scaled coordinates, x_s = S_x^-1 x, u_s = S_u^-1 u,
because a 2-norm mixing m^3/rev with Pa is meaningless; see :class:`Scaling`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from hydraulics.circuit import HydraulicParams
from observer.linear_model import (
    DEFAULT_SAMPLE_TIME_S,
    TABLE1_POLES,
    DiscreteModel,
    LinearisationPoint,
    LinearModel,
    PoleRow,
)

#: 1 bar per L/min in Pa s/m^3: the reference impedance of the crossover (see module doc).
BAR_PER_L_MIN_PA_S_M3 = 1e5 / (1e-3 / 60.0)

#: Paper, Fig. 5 discussion: crossover 41-73 rad/s, phase lag 161-173 deg, delay 0.041-0.069 s.
PAPER_FIG5 = {
    "crossover_rad_s": (41.0, 73.0),
    "phase_lag_deg": (161.0, 173.0),
    "delay_s": (0.041, 0.069),
}

#: Effective bulk modulus spread: assumed, typical +-20 % (entrained air, hose compliance and
#: temperature; DESIGN section 5 names K_oil as one end of the Fig. 5 band).
DEFAULT_BULK_MODULUS_FACTORS = (0.8, 1.0, 1.2)

#: Friction slope spread: assumed, typical 0.5-2 x the linearised c_v (seal wear, temperature;
#: 2 x 8 kN s/m stays below the 18 kN s/m that suppresses the limit cycle, DESIGN section 4).
DEFAULT_FRICTION_FACTORS = (0.5, 1.0, 2.0)

#: Prediction-error tolerance for the longest horizon: 10 bar, the larger alarm margin of
#: DESIGN section 6, in units of the pressure scale.
DEFAULT_TOLERANCE_PA = 10e5

#: Horizon of the predictive observer: n = 6 samples (30 ms at 5 ms, paper Validation).
DEFAULT_HORIZON_STEPS = 6


#: ||x_s||, ||u_s|| with every state (V, v, p_A, p_B) and input (V_d, F_L) at full scale.
FULL_SCALE_STATE_NORM = 2.0
FULL_SCALE_INPUT_NORM = math.sqrt(2.0)


# -- uncertainty set --------------------------------------------------------------------------
@dataclass(frozen=True)
class UncertaintySet:
    """Model uncertainty: operating points (m_eq, F_L) x K_oil factors x c_v factors.

    ``points`` are supplied by the caller (this package must not import the machine): e.g.
    ``Machine(payload).operating_point(phi)`` over the lift range and the payloads. Each factor
    multiplies the nominal value (``params.bulk_modulus_pa``, the model's linearised c_v).
    """

    points: tuple[LinearisationPoint, ...]
    bulk_modulus_factors: tuple[float, ...] = DEFAULT_BULK_MODULUS_FACTORS
    friction_factors: tuple[float, ...] = DEFAULT_FRICTION_FACTORS

    def __post_init__(self) -> None:
        if not self.points:
            raise ValueError("UncertaintySet.points is empty: give at least one (m_eq, F_L)")
        for name in ("bulk_modulus_factors", "friction_factors"):
            factors = getattr(self, name)
            if not factors or any(not (math.isfinite(f) and f > 0.0) for f in factors):
                raise ValueError(f"UncertaintySet.{name}={factors!r} must be positive numbers")

    @classmethod
    def from_pairs(
        cls,
        pairs: Iterable[LinearisationPoint | tuple[float, float]],
        bulk_modulus_factors: Sequence[float] = DEFAULT_BULK_MODULUS_FACTORS,
        friction_factors: Sequence[float] = DEFAULT_FRICTION_FACTORS,
    ) -> UncertaintySet:
        """From (m_eq_kg, load_force_n) pairs or :class:`LinearisationPoint` objects."""
        return cls(
            tuple(as_point(p) for p in pairs),
            tuple(float(f) for f in bulk_modulus_factors),
            tuple(float(f) for f in friction_factors),
        )

    def models(self, params: HydraulicParams, nominal: LinearModel) -> list[LinearModel]:
        """Every combination in the paper's form (Eq. 7-8 at mid-stroke), with ``nominal``'s
        K_Li and its c_v scaled by the friction factors."""
        out = []
        for k_factor in self.bulk_modulus_factors:
            k_oil = k_factor * params.bulk_modulus_pa
            p_k = params.with_override("hydraulics.bulk_modulus_pa", k_oil)
            for c_factor in self.friction_factors:
                for point in self.points:
                    out.append(
                        LinearModel.from_point(
                            p_k,
                            point,
                            c_v_n_s_m=c_factor * nominal.c_v_n_s_m,
                            k_li_m3_s_pa=nominal.k_li_m3_s_pa,
                        )
                    )
        return out


def as_point(p: LinearisationPoint | tuple[float, float]) -> LinearisationPoint:
    """A :class:`LinearisationPoint` from itself or an (m_eq_kg, load_force_n) pair."""
    if isinstance(p, LinearisationPoint):
        return p
    m_eq_kg, load_force_n = p
    return LinearisationPoint(float(m_eq_kg), float(load_force_n))


# -- (a) poles ------------------------------------------------------------------------------
def pole_table(model: LinearModel, *, with_reference: bool = True) -> str:
    """Table 1 of the paper for ``model``: mode, frequency [Hz], damping [-] (and Table 1)."""
    lines = [f"{'Mode':<20} {'Frequency (Hz)':>15} {'Damping (-)':>12}"]
    if with_reference:
        lines[0] += f"   {'Table 1 (Hz, -)':>16}"
    for row in model.gp_poles():
        line = f"{row.mode:<20} {row.frequency_hz:>15.3f} {row.damping:>12.3f}"
        ref = TABLE1_POLES.get(row.mode)
        if with_reference and ref is not None:
            line += f"   {ref[0]:>9.1f}, {ref[1]:.2f}"
        lines.append(line)
    return "\n".join(lines)


# -- (b) frequency response -----------------------------------------------------------------
def normalised_response(
    model: LinearModel,
    omega_rad_s: np.ndarray,
    *,
    sample_delay_s: float = 0.0,
    reference_impedance_pa_s_m3: float = BAR_PER_L_MIN_PA_S_M3,
) -> np.ndarray:
    """M(j w) = G_p(j w) exp(-j w T_s) / (n Z_ref): pressure per pump flow, in units of Z_ref."""
    scale = 1.0 / (model.speed_rev_s * reference_impedance_pa_s_m3)
    return model.frequency_response_dp(omega_rad_s, sample_delay_s) * scale


def phase_lag_deg(
    model: LinearModel,
    omega_rad_s: np.ndarray,
    *,
    sample_delay_s: float = 0.0,
    omega_start_rad_s: float = 1e-3,
    points_per_decade: int = 2000,
) -> np.ndarray:
    """-arg G_p(j w) in degrees, unwrapped continuously from ``omega_start_rad_s``, plus w T_s.

    The grid is fine enough (default 2000 points per decade) to follow the lightly damped
    resonance (damping 0.05 turns the phase by 180 deg over about 10 % of w_n).
    """
    w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    if np.any(w <= omega_start_rad_s):
        raise ValueError(f"frequencies must exceed omega_start_rad_s={omega_start_rad_s!r}")
    w_max = float(w.max())
    count = max(int(points_per_decade * math.log10(w_max / omega_start_rad_s)), 2)
    grid = np.unique(np.concatenate([np.geomspace(omega_start_rad_s, w_max, count), w]))
    phase = np.unwrap(np.angle(model.frequency_response_dp(grid)))
    lag = -np.degrees(np.interp(w, grid, phase)) + np.degrees(w * sample_delay_s)
    return lag


@dataclass(frozen=True)
class Crossover:
    """Crossover of |M| through 1 and the phase lag and equivalent delay there."""

    omega_rad_s: float
    phase_lag_deg: float
    delay_s: float
    phase_lag_without_sample_delay_deg: float
    delay_without_sample_delay_s: float


def crossover(
    model: LinearModel,
    *,
    sample_delay_s: float = DEFAULT_SAMPLE_TIME_S,
    reference_impedance_pa_s_m3: float = BAR_PER_L_MIN_PA_S_M3,
    omega_min_rad_s: float = 1e-2,
    omega_max_rad_s: float = 1e4,
) -> Crossover | None:
    """The highest w_c in [omega_min, omega_max] with |M(j w_c)| = 1 (see module doc).

    None if |M| stays below 1 over the whole range (or is still above 1 at its end).
    """
    grid = np.geomspace(omega_min_rad_s, omega_max_rad_s, 6001)

    def log_mag(w: np.ndarray | float) -> np.ndarray:
        m = normalised_response(
            model, np.atleast_1d(w), reference_impedance_pa_s_m3=reference_impedance_pa_s_m3
        )
        return np.log(np.abs(m))

    lm = log_mag(grid)
    above = np.nonzero(lm >= 0.0)[0]
    if above.size == 0 or above[-1] == grid.size - 1:
        return None
    i = int(above[-1])
    w_c = float(brentq(lambda w: float(log_mag(w)[0]), grid[i], grid[i + 1], xtol=1e-10))
    lag0 = float(phase_lag_deg(model, np.array([w_c]))[0])
    lag = lag0 + math.degrees(w_c * sample_delay_s)
    return Crossover(
        omega_rad_s=w_c,
        phase_lag_deg=lag,
        delay_s=math.radians(lag) / w_c,
        phase_lag_without_sample_delay_deg=lag0,
        delay_without_sample_delay_s=math.radians(lag0) / w_c,
    )


@dataclass(frozen=True)
class FrequencyBand:
    """[min, max] over the uncertainty set of the crossover quantities."""

    crossover_rad_s: tuple[float, float]
    phase_lag_deg: tuple[float, float]
    delay_s: tuple[float, float]
    phase_lag_without_sample_delay_deg: tuple[float, float]
    delay_without_sample_delay_s: tuple[float, float]
    models: int
    models_without_crossover: int


def frequency_band(
    models: Sequence[LinearModel],
    *,
    sample_delay_s: float = DEFAULT_SAMPLE_TIME_S,
    reference_impedance_pa_s_m3: float = BAR_PER_L_MIN_PA_S_M3,
) -> FrequencyBand:
    """Crossover frequency, phase lag and delay ranges over ``models`` (paper, Fig. 5)."""
    found = [
        c
        for c in (
            crossover(
                m,
                sample_delay_s=sample_delay_s,
                reference_impedance_pa_s_m3=reference_impedance_pa_s_m3,
            )
            for m in models
        )
        if c is not None
    ]
    if not found:
        raise ValueError(
            "no model of the uncertainty set has a crossover: |M| < 1 everywhere; lower "
            "reference_impedance_pa_s_m3"
        )

    def span(attr: str) -> tuple[float, float]:
        values = [getattr(c, attr) for c in found]
        return (float(min(values)), float(max(values)))

    return FrequencyBand(
        crossover_rad_s=span("omega_rad_s"),
        phase_lag_deg=span("phase_lag_deg"),
        delay_s=span("delay_s"),
        phase_lag_without_sample_delay_deg=span("phase_lag_without_sample_delay_deg"),
        delay_without_sample_delay_s=span("delay_without_sample_delay_s"),
        models=len(models),
        models_without_crossover=len(models) - len(found),
    )


def plot_frequency_response(
    nominal: LinearModel,
    models: Sequence[LinearModel],
    path: str,
    *,
    sample_delay_s: float = DEFAULT_SAMPLE_TIME_S,
    reference_impedance_pa_s_m3: float = BAR_PER_L_MIN_PA_S_M3,
    omega_rad_s: np.ndarray | None = None,
    title: str | None = None,
) -> str:
    """Fig. 5 style Bode band of M(j w) over ``models`` with ``nominal`` on top, PNG at ``path``.

    Magnitude in dB re Z_ref (0 dB = crossover); phase lag without and with the sample delay;
    the paper's crossover band is shaded. Uses the Agg canvas directly (no pyplot, no global
    backend switch). Returns ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w = np.geomspace(1.0, 1e3, 1500) if omega_rad_s is None else np.asarray(omega_rad_s)
    all_models = list(models) if models else [nominal]

    def mag_db(m: LinearModel) -> np.ndarray:
        resp = normalised_response(m, w, reference_impedance_pa_s_m3=reference_impedance_pa_s_m3)
        return 20.0 * np.log10(np.abs(resp))

    mags = np.array([mag_db(m) for m in all_models])
    lags = np.array([phase_lag_deg(m, w) for m in all_models])
    delay_deg = np.degrees(w * sample_delay_s)
    fig = Figure(figsize=(8.0, 6.5), dpi=110)
    FigureCanvasAgg(fig)
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    ax_m.fill_between(w, mags.min(0), mags.max(0), color="C0", alpha=0.3, label="uncertainty set")
    ax_m.semilogx(w, mag_db(nominal), color="C0", label="nominal")
    ax_m.axhline(0.0, color="k", lw=0.8)
    ax_p.fill_between(w, -lags.max(0), -lags.min(0), color="C0", alpha=0.3, label="G_p")
    ax_p.fill_between(
        w,
        -(lags.max(0) + delay_deg),
        -(lags.min(0) + delay_deg),
        color="C3",
        alpha=0.3,
        label=f"G_p with {sample_delay_s * 1e3:g} ms sample delay",
    )
    lag_nom = phase_lag_deg(nominal, w)
    ax_p.semilogx(w, -lag_nom, color="C0")
    ax_p.semilogx(w, -(lag_nom + delay_deg), color="C3")
    band = frequency_band(
        all_models,
        sample_delay_s=sample_delay_s,
        reference_impedance_pa_s_m3=reference_impedance_pa_s_m3,
    )
    for ax in (ax_m, ax_p):
        ax.axvspan(*PAPER_FIG5["crossover_rad_s"], color="0.5", alpha=0.15, label="paper crossover")
        ax.axvspan(*band.crossover_rad_s, color="C2", alpha=0.15, label="crossover here")
        ax.grid(True, which="both", lw=0.3)
    z_ref = reference_impedance_pa_s_m3 / BAR_PER_L_MIN_PA_S_M3
    ax_m.set_ylabel(f"|dp / Q| [dB re {z_ref:g} bar/(L/min)]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.legend(loc="lower left", fontsize=8)
    ax_p.legend(loc="lower left", fontsize=8)
    ax_m.set_title(title or "Frequency response of G_p(s) per pump flow (paper Fig. 5)")
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


# -- (c) robustness: Eq. 24-25 ----------------------------------------------------------------
@dataclass(frozen=True)
class Scaling:
    """Units for the norms of Eq. 24-25: x_s = x / (V, v, p, p), u_s = u / (V, F).

    :meth:`full_scale` uses V_max, the full-displacement cylinder speed n V_max / A_p (Eq. 1,
    quadrant I), the relief setting for pressures and A_p times it for the load force.
    """

    disp_m3: float
    velocity_mps: float
    pressure_pa: float
    load_force_n: float

    @classmethod
    def full_scale(cls, params: HydraulicParams) -> Scaling:
        v_max = params.pump.displacement_max_m3
        a_p = params.cylinder.piston_area_m2
        p_ref = params.relief.setting_pa
        return cls(v_max, params.pump.speed_rev_s * v_max / a_p, p_ref, a_p * p_ref)

    @property
    def state(self) -> np.ndarray:
        return np.array([self.disp_m3, self.velocity_mps, self.pressure_pa, self.pressure_pa])

    @property
    def input(self) -> np.ndarray:
        return np.array([self.disp_m3, self.load_force_n])

    def scaled(self, dm: DiscreteModel) -> tuple[np.ndarray, np.ndarray]:
        """S_x^-1 A S_x and S_x^-1 B S_u."""
        sx, su = self.state, self.input
        return dm.A * sx[None, :] / sx[:, None], dm.B * su[None, :] / sx[:, None]


@dataclass(frozen=True)
class ModelErrorNorms:
    """Eq. 24: Delta_A = max ||A - A0||_2, Delta_B likewise, in scaled coordinates.

    ``a_bar`` = ||A0||_2 + Delta_A bounds ||A||_2 of every model of the set.
    """

    delta_a: float
    delta_b: float
    a0_norm: float

    @property
    def a_bar(self) -> float:
        return self.a0_norm + self.delta_a


def model_error_norms(
    nominal: DiscreteModel, models: Sequence[DiscreteModel], scaling: Scaling
) -> ModelErrorNorms:
    """Delta_A, Delta_B (Eq. 24) over ``models`` (maxima over a finite set: corners included
    they bound the set if the error grows monotonically towards its edges)."""
    a0, b0 = scaling.scaled(nominal)
    da = db = 0.0
    for dm in models:
        a, b = scaling.scaled(dm)
        da = max(da, float(np.linalg.norm(a - a0, 2)))
        db = max(db, float(np.linalg.norm(b - b0, 2)))
    return ModelErrorNorms(da, db, float(np.linalg.norm(a0, 2)))


def prediction_error_bound(
    norms: ModelErrorNorms,
    horizon_steps: int,
    *,
    initial_error: float = 0.0,
    state_norm: float | Sequence[float] | np.ndarray = FULL_SCALE_STATE_NORM,
    input_norm: float | Sequence[float] | np.ndarray = FULL_SCALE_INPUT_NORM,
) -> np.ndarray:
    r"""Eq. 25 as a norm bound on the n-step prediction error, n = 0 .. horizon_steps.

    With x(k+1) = A x + B u (true) and \hat x(k+1) = A_0 \hat x + B_0 u (model), the error
    e = x - \hat x obeys e(k+1) = A e(k) + (A - A_0) \hat x(k) + (B - B_0) u(k), so

    .. math::

        \|e(k+n)\| \le \bar a^n \|e(k)\|
            + \sum_{i=0}^{n-1} \bar a^{n-i-1} (\Delta_A \|\hat x(k+i)\| + \Delta_B \|u(k+i)\|),
        \qquad \bar a = \|A_0\|_2 + \Delta_A.

    This is Eq. 25 read with norms: its (Delta_A A)^n is read as the bound a_bar^n on the
    true A^n, its Delta_B B u as Delta_B ||u||; the Delta_A ||x_hat|| term, absent from the
    printed Eq. 25, is needed for a bound (the model error acts on the state too). All norms
    in :class:`Scaling` units. ``state_norm``/``input_norm``: bounds on ||x_hat(k+i)|| and
    ||u(k+i)||, scalars or sequences over i (defaults: every state and input at full scale).
    """
    if horizon_steps < 0:
        raise ValueError(f"horizon_steps={horizon_steps!r} must be >= 0")
    xs = np.broadcast_to(np.asarray(state_norm, dtype=float), (max(horizon_steps, 1),))
    us = np.broadcast_to(np.asarray(input_norm, dtype=float), (max(horizon_steps, 1),))
    a_bar = norms.a_bar
    out = np.empty(horizon_steps + 1)
    err = float(initial_error)
    out[0] = err
    for i in range(horizon_steps):
        err = a_bar * err + norms.delta_a * xs[i] + norms.delta_b * us[i]
        out[i + 1] = err
    return out


def longest_horizon(
    norms: ModelErrorNorms,
    tolerance: float,
    *,
    initial_error: float = 0.0,
    state_norm: float = FULL_SCALE_STATE_NORM,
    input_norm: float = FULL_SCALE_INPUT_NORM,
    max_steps: int = 10_000,
) -> int:
    """Largest n with the Eq. 25 bound <= ``tolerance`` (scaled units); 0 if even n = 1 fails.

    The bound is monotone in n (e_{n+1} = a_bar e_n + c with c >= 0 moves steadily towards
    its fixed point or grows), so the first violation ends the search; ``max_steps`` if it
    never exceeds the tolerance.
    """
    if tolerance < initial_error:
        return 0
    a_bar = norms.a_bar
    injected = norms.delta_a * state_norm + norms.delta_b * input_norm
    err = float(initial_error)
    for n in range(1, max_steps + 1):
        err = a_bar * err + injected
        if err > tolerance:
            return n - 1
    return max_steps


# -- the report -----------------------------------------------------------------------------
def _pair(values: tuple[float, float]) -> list[float]:
    return [float(values[0]), float(values[1])]


def _robustness(
    params: HydraulicParams,
    nominal: LinearModel,
    models: Sequence[LinearModel],
    scaling: Scaling,
    sample_time_s: float,
    horizon_steps: int,
    tolerance_pa: float,
    state_norm: float,
) -> dict[str, object]:
    dm0 = nominal.discretise(sample_time_s)
    norms = model_error_norms(dm0, [m.discretise(sample_time_s) for m in models], scaling)
    u_norm = math.hypot(1.0, nominal.point.load_force_n / scaling.load_force_n)
    tol = tolerance_pa / scaling.pressure_pa
    bound = prediction_error_bound(norms, horizon_steps, state_norm=state_norm, input_norm=u_norm)
    n_max = longest_horizon(norms, tol, state_norm=state_norm, input_norm=u_norm)
    return {
        "delta_a": norms.delta_a,
        "delta_b": norms.delta_b,
        "a0_norm": norms.a0_norm,
        "bound_scaled": bound.tolist(),
        "bound_pa": (bound * scaling.pressure_pa).tolist(),
        "tolerance_pa": float(tolerance_pa),
        "longest_horizon_steps": n_max,
        "longest_horizon_s": n_max * sample_time_s,
        "state_norm": float(state_norm),
        "input_norm": u_norm,
        "models": len(models),
    }


def analysis_report(
    params: HydraulicParams,
    operating_point: LinearisationPoint,
    uncertainty_points: Iterable[LinearisationPoint | tuple[float, float]],
    *,
    sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
    bulk_modulus_factors: Sequence[float] = DEFAULT_BULK_MODULUS_FACTORS,
    friction_factors: Sequence[float] = DEFAULT_FRICTION_FACTORS,
    reference_impedance_pa_s_m3: float = BAR_PER_L_MIN_PA_S_M3,
    horizon_steps: int = DEFAULT_HORIZON_STEPS,
    tolerance_pa: float = DEFAULT_TOLERANCE_PA,
    state_norm: float = FULL_SCALE_STATE_NORM,
    c_v_n_s_m: float | None = None,
) -> dict[str, object]:
    """Everything ``skidsteer analyze`` shows, JSON-ready (floats, lists, strings, None).

    Keys: ``poles`` (Table 1 rows), ``F``, ``G``, ``G_load``, ``C`` (continuous, nested lists),
    ``crossover_rad_s``, ``phase_lag_deg``, ``delay_s`` ([min, max] over the uncertainty set,
    the sample delay T = ``sample_time_s`` counted, comparable with the paper),
    ``phase_lag_without_sample_delay_deg``, ``delay_without_sample_delay_s``, ``nominal``
    (the same at ``operating_point``), ``operating_point``, ``uncertainty``,
    ``robustness`` (Eq. 24-25 over the whole set, i.e. one fixed model, and ``scheduled``:
    K_oil and c_v only, the model scheduled on the operating point), ``paper`` (Fig. 5 and
    Table 1 values for comparison) and ``normalisation``.

    The Eq. 25 bound uses ``state_norm`` for ||x_hat(k+i)|| (scaled; default 2.0: every state
    at full scale) and, for ||u||, full displacement with the operating point's load force.
    """
    nominal = LinearModel.from_point(params, operating_point, c_v_n_s_m=c_v_n_s_m)
    uncertainty = UncertaintySet.from_pairs(
        uncertainty_points, bulk_modulus_factors, friction_factors
    )
    models = uncertainty.models(params, nominal)
    band = frequency_band(
        models,
        sample_delay_s=sample_time_s,
        reference_impedance_pa_s_m3=reference_impedance_pa_s_m3,
    )
    c_nom = crossover(
        nominal,
        sample_delay_s=sample_time_s,
        reference_impedance_pa_s_m3=reference_impedance_pa_s_m3,
    )
    scaling = Scaling.full_scale(params)
    scheduled = UncertaintySet(
        (operating_point,), uncertainty.bulk_modulus_factors, uncertainty.friction_factors
    ).models(params, nominal)
    return {
        "poles": [_pole_dict(r) for r in nominal.gp_poles()],
        "F": nominal.F.tolist(),
        "G": nominal.G.tolist(),
        "G_load": nominal.G_load.tolist(),
        "C": nominal.C.tolist(),
        "state_names": ["disp_m3", "v_mps", "p_a_pa", "p_b_pa"],
        "input_names": ["disp_cmd_m3", "load_force_n"],
        "crossover_rad_s": _pair(band.crossover_rad_s),
        "phase_lag_deg": _pair(band.phase_lag_deg),
        "delay_s": _pair(band.delay_s),
        "phase_lag_without_sample_delay_deg": _pair(band.phase_lag_without_sample_delay_deg),
        "delay_without_sample_delay_s": _pair(band.delay_without_sample_delay_s),
        "models_without_crossover": band.models_without_crossover,
        "sample_time_s": sample_time_s,
        "nominal": None if c_nom is None else dataclasses.asdict(c_nom),
        "operating_point": operating_point.as_dict(),
        "model": {
            k: v
            for k, v in nominal.as_dict().items()
            if k not in ("F", "G", "G_load", "C", "operating_point")
        },
        "uncertainty": {
            "m_eq_kg": _pair(
                (
                    min(p.m_eq_kg for p in uncertainty.points),
                    max(p.m_eq_kg for p in uncertainty.points),
                )
            ),
            "points": len(uncertainty.points),
            "bulk_modulus_factors": list(uncertainty.bulk_modulus_factors),
            "friction_factors": list(uncertainty.friction_factors),
            "models": len(models),
        },
        "robustness": {
            "scaling": dataclasses.asdict(scaling),
            "horizon_steps": horizon_steps,
            "fixed_model": _robustness(
                params,
                nominal,
                models,
                scaling,
                sample_time_s,
                horizon_steps,
                tolerance_pa,
                state_norm,
            ),
            "scheduled": _robustness(
                params,
                nominal,
                scheduled,
                scaling,
                sample_time_s,
                horizon_steps,
                tolerance_pa,
                state_norm,
            ),
        },
        "paper": {
            "crossover_rad_s": list(PAPER_FIG5["crossover_rad_s"]),
            "phase_lag_deg": list(PAPER_FIG5["phase_lag_deg"]),
            "delay_s": list(PAPER_FIG5["delay_s"]),
            "table1": [
                {"mode": k, "frequency_hz": v[0], "damping": v[1]} for k, v in TABLE1_POLES.items()
            ],
        },
        "normalisation": (
            f"|G_p(jw)| / (n Z_ref), Z_ref = {reference_impedance_pa_s_m3:.4g} Pa s/m^3 "
            f"({reference_impedance_pa_s_m3 / BAR_PER_L_MIN_PA_S_M3:g} bar/(L/min)); crossover "
            "= highest w with magnitude 1; delay = phase lag / crossover"
        ),
    }


def _pole_dict(row: PoleRow) -> dict[str, float | str]:
    return {
        "mode": row.mode,
        "frequency_hz": row.frequency_hz,
        "damping": row.damping,
        "real_1_s": row.real_1_s,
        "imag_rad_s": row.imag_rad_s,
    }
