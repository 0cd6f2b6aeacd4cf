r"""Identification of the linear model's uncertain parameters from a measured log.

The paper's model parameters are "unknown, uncertain and/or slowly varying"; they come from
"machine specifications and model identification measurements". The specifications (A_p,
alpha, n, V_max, the line and charge volumes, the seal's Coulomb force) are taken as known;
five parameters are fitted:

============================  ===============================================================
``bulk_modulus_pa``           effective K of Eq. 7-8 (C_HA, C_HB on the nominal volumes)
``m_eq_kg``                   equivalent mass at the cylinder (Eq. 3-4), one value for the log
``c_v_n_s_m``                 viscous friction coefficient c_v (Eq. 3)
``tau_p_s``                   pump displacement time constant tau_p (Eq. 9)
``k_li_m3_s_pa``              lumped leakage K_Li (Eq. 5-6)
============================  ===============================================================

Method: output error over windows (multiple shooting). The log is cut into windows of
``window_s``; in each the discretised model of the observer (Eq. 17, ZOH, with the low side on
the charge line chosen by the sign of the measured dp, as :mod:`observer.predictive` does, and
C_HA, C_HB of Eq. 7-8 at the window's mean measured piston position instead of mid-stroke, so
that K is the oil's and holds over the whole stroke) is simulated from the measured input
u = V_d alone, from a fitted initial state, and its outputs (V, p_A, p_B and the cylinder
position x, the integral of v) are compared with the measured ones. The load force is an
estimated disturbance, one constant per window (Eq. 15). The fit is
``scipy.optimize.least_squares`` on the residuals weighted by the sensors' noise:

.. math::

    \min_{\theta, \{x_{0,w}, F_{L,w}\}} \sum_w \sum_k
        \| W (y_{meas}(k) - \hat y(k; \theta, x_{0,w}, F_{L,w})) \|^2

Standard errors come from the Jacobian at the optimum: the cluster-robust ("sandwich") form
(J^T J)^{-1} (\sum_w J_w^T r_w r_w^T J_w) (J^T J)^{-1}, with one cluster per window, because the
residuals within a window are correlated (model error); the plain s^2 (J^T J)^{-1} is returned
beside it. Both scale with the residual, and vanish where the model fits the log exactly (ideal
sensors at rest) whatever the log holds; so excitation is judged also from the log's own
information at the sensors' noise, sqrt(diag((J^T J)^{-1})) with the residuals weighted by that
noise and the prior's rows in J (:func:`information_se`): a parameter the log does not move keeps
the prior's spread. A parameter whose relative standard error, the larger of the two, exceeds
``excited_rel_se`` is reported as not excited by the log (a warning): it is held at its
specification, the others are fitted again beside it, and it has no standard error (NaN).

This module sees only measured signals and known inputs (never the truth) and imports neither
the machine nor the simulation.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hydraulics.circuit import HydraulicParams
from hydraulics.parameters import ParameterFileError, Parameters, param, read_toml, whole
from observer.linear_model import LinearModel, lumped_leakage_m3_s_pa

#: The fitted parameters, in the order of the parameter vector (all fitted as logarithms).
PARAMETER_NAMES = ("bulk_modulus_pa", "m_eq_kg", "c_v_n_s_m", "tau_p_s", "k_li_m3_s_pa")
PARAMETER_UNITS = {
    "bulk_modulus_pa": "Pa",
    "m_eq_kg": "kg",
    "c_v_n_s_m": "N s/m",
    "tau_p_s": "s",
    "k_li_m3_s_pa": "m^3/(s Pa)",
}
MODEL_FORMAT = "skidsteer-linear-model/1"


class IdentificationError(ValueError):
    """The log cannot be fitted as asked (too short, no usable window, bad model file)."""


@dataclass(frozen=True)
class IdentificationSettings(Parameters):
    window_s: float = param(
        0.3,
        "s",
        "chosen: two periods of the 6.5 Hz pressure resonance (Table 1), short enough that the "
        "load force is nearly constant over a window",
        gt=0.0,
        le=5.0,
    )
    pressure_noise_pa: float = param(
        0.5e5,
        "Pa",
        "weight: the realistic pressure sensor (skidsteer.run.sensors, 0.5 bar)",
        gt=0.0,
    )
    displacement_noise_m3: float = param(
        0.2e-6, "m^3/rev", "weight: the realistic swash sensor (0.2 cm^3/rev)", gt=0.0
    )
    position_noise_m: float = param(
        0.5e-3, "m", "weight: the realistic position sensor (0.5 mm)", gt=0.0
    )
    end_margin_m: float = param(
        0.01,
        "m",
        "assumed, typical: windows this close to an end stop are left out (the stop is not in "
        "the linear model)",
        ge=0.0,
    )
    pressure_min_pa: float = param(
        3e5,
        "Pa",
        "assumed: windows with a pressure below this are left out (cavitation is not linear)",
    )
    pressure_max_pa: float = param(
        190e5,
        "Pa",
        "windows above this are left out: the relief valves crack at 210 bar (DESIGN 4)",
        gt=0.0,
    )
    excited_rel_se: float = param(
        0.25,
        "-",
        "assumed: a parameter whose standard error exceeds this fraction of its value is not "
        "excited by the log",
        gt=0.0,
    )
    prior_rel_sd: float = param(
        1.0,
        "-",
        "assumed: the specifications (the starting values) are good to a factor of e; a weak "
        "prior residual (log theta - log theta_spec) / this keeps a parameter the log does not "
        "excite at its specification instead of letting it drift to 0",
        gt=0.0,
    )
    max_windows: int = whole(
        400,
        "windows",
        "bound on the problem size (about 2 minutes of log at 0.3 s); a log with more usable "
        "windows is fitted on this many spread evenly over it, with a warning",
        ge=3,
    )


@dataclass(frozen=True)
class MeasuredLog:
    """What the observer measures, on its sample grid (period ``sample_time_s``).

    ``disp_m3`` (V), ``p_a_pa``, ``p_b_pa`` (y of Eq. 12), ``x_m`` the cylinder extension and
    ``u_m3`` the displacement command V_d applied from each sample on (u of Eq. 10); all (N,).
    """

    t_s: np.ndarray
    disp_m3: np.ndarray
    p_a_pa: np.ndarray
    p_b_pa: np.ndarray
    x_m: np.ndarray
    u_m3: np.ndarray
    sample_time_s: float

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name in ("disp_m3", "p_a_pa", "p_b_pa", "x_m", "u_m3"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,):
                raise IdentificationError(f"log {name} has shape {a.shape}, expected ({n},)")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "t_s", np.asarray(self.t_s, dtype=float))

    def slice(self, start: int, stop: int) -> MeasuredLog:
        cut = {k: getattr(self, k)[start:stop] for k in ("t_s", "disp_m3", "p_a_pa", "p_b_pa")}
        cut.update(x_m=self.x_m[start:stop], u_m3=self.u_m3[start:stop])
        return MeasuredLog(**cut, sample_time_s=self.sample_time_s)


@dataclass(frozen=True)
class IdentifiedModel:
    """The linear model's five parameters with standard errors, and how the fit went."""

    values: dict[str, float]
    standard_errors: dict[str, float]
    standard_errors_iid: dict[str, float]
    excited: dict[str, bool]
    sample_time_s: float
    windows: int = 0
    samples: int = 0
    rms_residual: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    source: str = ""

    def overrides(self) -> dict[str, float]:
        """The run-parameter names (see ``skidsteer params``) that carry this model into the
        observer: the observer's hydraulics and its m_eq and c_v."""
        return model_overrides(self.values)

    def to_toml(self) -> str:
        """The MODEL.toml text (deterministic: same model, same bytes)."""
        lines = [
            "# The linear model of the lift function, identified from a log (skidsteer identify).",
            "# [model] is what `skidsteer observe --model` and `skidsteer run --model` use.",
            f'format = "{MODEL_FORMAT}"',
            f"source = {_toml_str(self.source)}",
            f"sample_time_s = {_num(self.sample_time_s)}",
            "",
            "[model]",
        ]
        for k in PARAMETER_NAMES:
            lines.append(f"{k} = {_num(self.values[k])}  # {PARAMETER_UNITS[k]}")
        lines += ["", "[standard_error]  # cluster-robust, one cluster per window"]
        lines += [f"{k} = {_num(self.standard_errors[k])}" for k in PARAMETER_NAMES]
        lines += ["", "[standard_error_iid]  # s^2 (J^T J)^-1"]
        lines += [f"{k} = {_num(self.standard_errors_iid[k])}" for k in PARAMETER_NAMES]
        lines += ["", "[excited]"]
        lines += [f"{k} = {'true' if self.excited[k] else 'false'}" for k in PARAMETER_NAMES]
        lines += ["", "[fit]", f"windows = {self.windows}", f"samples = {self.samples}"]
        lines += [f"rms_residual_{k} = {_num(v)}" for k, v in sorted(self.rms_residual.items())]
        lines.append("warnings = [" + ", ".join(_toml_str(w) for w in self.warnings) + "]")
        lines += ["", "[overrides]  # [model] as run parameters, to read; [model] is used"]
        lines += [f'"{k}" = {_num(v)}' for k, v in self.overrides().items()]
        return "\n".join(lines) + "\n"


def _num(v: float) -> str:
    return repr(float(v)) if math.isfinite(v) else ("nan" if math.isnan(v) else "inf")


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def model_overrides(values: Mapping[str, float]) -> dict[str, float]:
    """Run-parameter overrides carrying a model: K, tau_p, c_v and the lumped leakage (all on
    the pump's cross-port share, the piston seal's and the case drain's set to 0) into
    ``hydraulics.*``, m_eq and c_v into ``observer.*``."""
    return {
        "hydraulics.bulk_modulus_pa": float(values["bulk_modulus_pa"]),
        "hydraulics.pump.tau_s": float(values["tau_p_s"]),
        "hydraulics.friction.viscous_n_s_m": float(values["c_v_n_s_m"]),
        "hydraulics.cylinder.internal_leakage_m3_s_pa": 0.0,
        "hydraulics.pump.case_drain_m3_s_pa": 0.0,
        "hydraulics.pump.cross_port_leakage_m3_s_pa": float(values["k_li_m3_s_pa"]),
        "observer.m_eq_kg": float(values["m_eq_kg"]),
        "observer.viscous_n_s_m": float(values["c_v_n_s_m"]),
    }


def model_hydraulics(base: HydraulicParams, values: Mapping[str, float]) -> HydraulicParams:
    """``base`` (the machine's specifications) with a model's K, tau_p, c_v and K_Li."""
    out = base
    for name, value in model_overrides(values).items():
        if name.startswith("hydraulics."):
            out = out.with_override(name, value)
    return out


def linear_model(
    base: HydraulicParams, values: Mapping[str, float], low_side_on_charge: str | None
) -> LinearModel:
    """The observer's continuous model (Eq. 10-15) for a parameter set, as
    :func:`observer.predictive.design` builds it (load force 0: it is an input)."""
    return LinearModel.from_params(
        model_hydraulics(base, values),
        float(values["m_eq_kg"]),
        0.0,
        c_v_n_s_m=float(values["c_v_n_s_m"]),
        low_side_on_charge=low_side_on_charge,  # type: ignore[arg-type]
    )


def default_guess(base: HydraulicParams, m_eq_kg: float) -> dict[str, float]:
    """The starting point: the specifications' values (``base``) and a guess of m_eq."""
    return {
        "bulk_modulus_pa": base.bulk_modulus_pa,
        "m_eq_kg": float(m_eq_kg),
        "c_v_n_s_m": base.friction.viscous_n_s_m,
        "tau_p_s": base.pump.tau_s,
        "k_li_m3_s_pa": lumped_leakage_m3_s_pa(base),
    }


def usable_windows(
    log: MeasuredLog,
    base: HydraulicParams,
    settings: IdentificationSettings,
    refused: dict[str, int] | None = None,
) -> list[int]:
    """Start indices of every usable window: whole windows away from the end stops, the
    relief setting and cavitation (:func:`spread_windows` picks the fit's from them). The
    windows refused are counted by reason into ``refused`` if given."""
    w = _window_samples(log, settings)
    stroke = base.cylinder.stroke_m
    starts = []
    counts = refused if refused is not None else {}
    for s in range(0, len(log.t_s) - w + 1, w):
        sl = slice(s, s + w)
        x = log.x_m[sl]
        p = np.concatenate([log.p_a_pa[sl], log.p_b_pa[sl]])
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
            reason = "not finite"
        elif x.min() < settings.end_margin_m or x.max() > stroke - settings.end_margin_m:
            reason = "at an end stop"
        elif p.min() < settings.pressure_min_pa:
            reason = "a pressure below the fit's range"
        elif p.max() > settings.pressure_max_pa:
            reason = "a pressure above the fit's range"
        else:
            starts.append(s)
            continue
        counts[reason] = counts.get(reason, 0) + 1
    return starts


def spread_windows(starts: list[int], max_windows: int) -> list[int]:
    """At most ``max_windows`` of ``starts``, evenly spaced over them (first and last kept):
    the whole log counts, not only its beginning, when it is longer than the bound."""
    if len(starts) <= max_windows:
        return list(starts)
    pick = np.unique(np.round(np.linspace(0, len(starts) - 1, max_windows)).astype(int))
    return [starts[i] for i in pick]


def _window_samples(log: MeasuredLog, settings: IdentificationSettings) -> int:
    return max(int(round(settings.window_s / log.sample_time_s)), 4)


def _simulate_kernel(x0, load, u, side_b, a_b, b_b, a_a, b_a, f_c, v_c, out):
    """The windows' simulation loop (Eq. 17 with the observer's load input), compiled."""
    nw, w_len = u.shape
    x = np.empty(5)
    xn = np.empty(5)
    for w in range(nw):
        for i in range(5):
            x[i] = x0[w, i]
        for k in range(w_len):
            out[w, k, 0] = x[0]
            out[w, k, 1] = x[2]
            out[w, k, 2] = x[3]
            out[w, k, 3] = x[4]
            u0 = u[w, k]
            u1 = load[w] + f_c * math.tanh(x[1] / v_c)
            a = a_b[w] if side_b[w, k] else a_a[w]
            b = b_b[w] if side_b[w, k] else b_a[w]
            for i in range(5):
                acc = b[i, 0] * u0 + b[i, 1] * u1
                for j in range(5):
                    acc += a[i, j] * x[j]
                xn[i] = acc
            for i in range(5):
                x[i] = xn[i]


def _expm_small(m: np.ndarray) -> np.ndarray:
    """exp(m) of small, well-scaled matrices (a stack, ``(..., n, n)``): Taylor series to 14
    terms after scaling by 2^-s to a norm <= 1/4, then s squarings (truncation error below
    1e-16 relative); some 50x faster than scipy.linalg.expm's Pade path on 7 x 7 here."""
    norm = float(np.max(np.sum(np.abs(m), axis=-1)))
    s = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    a = m / (2.0**s)
    term = np.broadcast_to(np.eye(m.shape[-1]), m.shape).copy()
    out = term.copy()
    for k in range(1, 15):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def _compiled(fn: Any) -> Any:
    from numba import njit

    try:
        return njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # no writable cache directory: compiled each process
        return njit(cache=False, nogil=True)(fn)


_simulate_compiled = _compiled(_simulate_kernel)


def compile_kernel() -> None:
    """Compile (or load from numba's cache) the fit's simulation loop for the argument types
    :meth:`_Problem.simulate` passes, on one window of two samples."""
    zeros = np.zeros
    _simulate_compiled(
        zeros((1, 5)),
        zeros(1),
        zeros((1, 2)),
        zeros((1, 2), dtype=np.bool_),
        zeros((1, 5, 5)),
        zeros((1, 5, 2)),
        zeros((1, 5, 5)),
        zeros((1, 5, 2)),
        1.0,
        1.0,
        np.empty((1, 2, 4)),
    )


class _Problem:
    """The residual function over windows, vectorised over windows."""

    def __init__(
        self,
        log: MeasuredLog,
        base: HydraulicParams,
        settings: IdentificationSettings,
        starts: list[int],
    ) -> None:
        self.base = base
        self.T = log.sample_time_s
        self.W = _window_samples(log, settings)
        idx = np.array(starts)[:, None] + np.arange(self.W)[None, :]
        self.u = np.ascontiguousarray(log.u_m3[idx])
        self.y = np.stack(
            [log.disp_m3[idx], log.p_a_pa[idx], log.p_b_pa[idx], log.x_m[idx]], axis=-1
        )
        self.side_b = np.ascontiguousarray((log.p_a_pa[idx] - log.p_b_pa[idx]) >= 0.0)
        self.nw = len(starts)
        v_max = base.pump.displacement_max_m3
        # Nuisance scales: V, v, p_A, p_B, x, F_L (the fit works on numbers near 1).
        self.nscale = np.array([v_max, 0.2, 1e7, 1e7, 0.1, 1e4])
        self.weights = np.array(
            [
                settings.displacement_noise_m3,
                settings.pressure_noise_pa,
                settings.pressure_noise_pa,
                settings.position_noise_m,
            ]
        )
        a_p = base.cylinder.piston_area_m2
        alpha = base.cylinder.area_ratio
        self.a_p, self.alpha, self.n = a_p, alpha, base.pump.speed_rev_s
        # C_HA, C_HB of Eq. 7-8 at each window's measured piston position, not at mid-stroke:
        # a log that moves over part of the stroke then gives a K that holds at any position
        # (the effective one on the specified line volume: a line volume the specification
        # gets wrong is absorbed into it).
        cyl = base.cylinder
        x_w = np.clip(np.mean(self.y[:, :, 3], axis=1), 0.0, cyl.stroke_m)
        vol_a = cyl.line_volume_m3 + a_p * x_w
        vol_b = cyl.line_volume_m3 + alpha * a_p * (cyl.stroke_m - x_w)
        lm0 = linear_model(base, default_guess(base, 1e4), None)
        self.volumes = []
        for side in ("b", "a"):
            lm = linear_model(base, default_guess(base, 1e4), side)
            self.volumes.append(
                (vol_a, vol_b, lm.c_ha_m3_pa - lm0.c_ha_m3_pa, lm.c_hb_m3_pa - lm0.c_hb_m3_pa)
            )
        self.expm_scale = np.array([v_max, 0.2, 1e7, 1e7, 0.1, v_max, 1e4])
        self.f_template = np.zeros((7, 7))
        self.f_template[4, 1] = 1.0  # x' = v
        self.f_c = base.friction.coulomb_n
        self.v_c = base.friction.coulomb_velocity_mps
        # Initial nuisance: the measured first sample; v from the position's slope over the
        # first samples; F_L from the measured pressures (statics).
        y0 = self.y[:, 0, :]
        k = min(5, self.W)
        slope = np.polyfit(self.T * np.arange(k), self.y[:, :k, 3].T, 1)[0]
        f0 = a_p * y0[:, 1] - alpha * a_p * y0[:, 2]
        self.nuis0 = np.column_stack([y0[:, 0], slope, y0[:, 1], y0[:, 2], y0[:, 3], f0])

    def unpack(self, z: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
        values = dict(zip(PARAMETER_NAMES, np.exp(z[:5]).tolist()))
        nuis = z[5:].reshape(self.nw, 6) * self.nscale
        return values, nuis

    def pack(self, values: Mapping[str, float], nuis: np.ndarray) -> np.ndarray:
        g = np.log([values[k] for k in PARAMETER_NAMES])
        return np.concatenate([g, (nuis / self.nscale).ravel()])

    def matrices(self, values: Mapping[str, float]) -> tuple[np.ndarray, ...]:
        """(A, B) per window of side B and of side A on the charge line (Eq. 13-15, 17), as
        :func:`linear_model` builds them but with C = volume(x_w) / K at the window's
        position x_w (Eq. 7-8); the charge line's share, gas-dominated, is held at the
        specification's K, which changes it by under 0.5 % for K +-50 %. Each (windows, 5, 5)
        and (windows, 5, 2)."""
        k = values["bulk_modulus_pa"]
        m, c_v = values["m_eq_kg"], values["c_v_n_s_m"]
        k_li, tau = values["k_li_m3_s_pa"], values["tau_p_s"]
        a_p, alpha, n = self.a_p, self.alpha, self.n
        out = []
        for vol_a, vol_b, c_l_a, c_l_b in self.volumes:
            c_a, c_b = vol_a / k + c_l_a, vol_b / k + c_l_b
            f = np.broadcast_to(self.f_template, (self.nw, 7, 7)).copy()
            f[:, 0, 0] = -1.0 / tau
            f[:, 1, 1], f[:, 1, 2], f[:, 1, 3] = -c_v / m, a_p / m, -alpha * a_p / m
            f[:, 2, 0], f[:, 2, 1] = n / c_a, -a_p / c_a
            f[:, 2, 2], f[:, 2, 3] = -k_li / c_a, k_li / c_a
            f[:, 3, 0], f[:, 3, 1] = -alpha * n / c_b, alpha * a_p / c_b
            f[:, 3, 2], f[:, 3, 3] = k_li / c_b, -k_li / c_b
            f[:, 0, 5] = 1.0 / tau
            f[:, 1, 6] = -1.0 / m
            # expm in scaled units (V_max, 0.2 m/s, 100 bar, 0.1 m; V_max, 10 kN): the raw
            # matrix spans 1e10 and scipy's scaling-and-squaring then costs 50x more.
            s = self.expm_scale
            e = _expm_small((f / s[:, None]) * s[None, :] * self.T)
            e = (e * s[:, None]) / s[None, :]
            out += [np.ascontiguousarray(e[:, :5, :5]), np.ascontiguousarray(e[:, :5, 5:7])]
        return tuple(out)

    def simulate(self, values: Mapping[str, float], nuis: np.ndarray) -> np.ndarray:
        """Model outputs (V, p_A, p_B, x), shape (windows, W, 4)."""
        a_b, b_b, a_a, b_a = self.matrices(values)
        out = np.empty((self.nw, self.W, 4))
        _simulate_compiled(
            np.ascontiguousarray(nuis[:, :5]),
            np.ascontiguousarray(nuis[:, 5]),
            self.u,
            self.side_b,
            a_b,
            b_b,
            a_a,
            b_a,
            self.f_c,
            self.v_c,
            out,
        )
        return out

    def residuals(self, z: np.ndarray) -> np.ndarray:
        values, nuis = self.unpack(z)
        fit = ((self.simulate(values, nuis) - self.y) / self.weights).ravel()
        return np.concatenate([fit, (z[:5] - self.prior) / self.prior_sd])

    def sparsity(self):
        from scipy.sparse import lil_matrix

        rows_per = self.W * 4
        m = lil_matrix((self.nw * rows_per + 5, 5 + 6 * self.nw), dtype=int)
        m[:, :5] = 1
        for w in range(self.nw):
            m[w * rows_per : (w + 1) * rows_per, 5 + 6 * w : 11 + 6 * w] = 1
        return m


HELD_PRIOR_SD = 1e-6  # a held parameter's prior: its specification to a millionth
# At rest the low side sits at the charge pressure (its relief's override: about 1 bar above
# the setting); farther off than this, a transducer's zero is suspect.
REST_PRESSURE_TOLERANCE_PA = 3e5


def rest_pressure_doubt(log: MeasuredLog, base: HydraulicParams) -> str | None:
    """A warning if the low side's pressure at rest (|V| < 2 % V_max, for 20 samples or more)
    is farther than ``REST_PRESSURE_TOLERANCE_PA`` from the charge pressure: a zero offset on
    a transducer goes into the leakage coefficient, unnoticed by the fit."""
    rest = np.abs(log.disp_m3) < 0.02 * base.pump.displacement_max_m3
    low = np.where(log.p_a_pa >= log.p_b_pa, log.p_b_pa, log.p_a_pa)[rest]
    low = low[np.isfinite(low)]
    if low.size < 20:
        return None
    at_rest, charge = float(np.median(low)), base.charge.relief_setting_pa
    if abs(at_rest - charge) <= REST_PRESSURE_TOLERANCE_PA:
        return None
    return (
        f"the low side reads {at_rest / 1e5:.1f} bar at rest (median of {low.size} samples) "
        f"where the charge pressure is {charge / 1e5:.1f} bar: a transducer zero offset goes "
        "into k_li_m3_s_pa; check the zeros, or set hydraulics.charge.relief_setting_pa"
    )


def _fit(prob: _Problem, z_start: np.ndarray) -> tuple[Any, dict[str, float], Any, Any, Any]:
    """One least-squares fit from ``z_start``: (result, values, nuisance parameters, and the
    cluster-robust and plain relative standard errors of the five parameters)."""
    from scipy.optimize import least_squares

    res = least_squares(
        prob.residuals,
        z_start,
        jac_sparsity=prob.sparsity(),
        method="trf",
        x_scale="jac",
        xtol=1e-8,
        ftol=1e-8,
        max_nfev=100,
    )
    values, nuis = prob.unpack(res.x)
    J = res.jac.toarray() if hasattr(res.jac, "toarray") else np.asarray(res.jac)
    r = res.fun
    n_res, n_par = J.shape
    jtj_inv = np.linalg.pinv(J.T @ J, rcond=1e-13)
    s2 = float(r @ r) / max(n_res - n_par, 1)
    cov_iid = s2 * jtj_inv[:5, :5]
    rows_per = prob.W * 4  # the prior's 5 rows come last and belong to no window
    g = np.stack(
        [
            J[w * rows_per : (w + 1) * rows_per].T @ r[w * rows_per : (w + 1) * rows_per]
            for w in range(prob.nw)
        ]
    )
    meat = g.T @ g * prob.nw / max(prob.nw - 1, 1)
    cov = (jtj_inv @ meat @ jtj_inv)[:5, :5]
    se_log = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se_log_iid = np.sqrt(np.maximum(np.diag(cov_iid), 0.0))
    return res, values, nuis, se_log, se_log_iid


def information_se(res: Any) -> np.ndarray:
    """The relative standard errors the log's own information allows for the five
    parameters: sqrt(diag((J^T J)^-1)) of the fit's Jacobian, whose rows are the residuals
    weighted by the sensors' noise and the prior's rows. Unlike the standard errors from the
    residual, these do not vanish when the residual does (a log the model fits exactly, such as
    ideal sensors at rest): a parameter the log does not move keeps the prior's spread."""
    J = res.jac.toarray() if hasattr(res.jac, "toarray") else np.asarray(res.jac)
    cov = np.linalg.pinv(J.T @ J, rcond=1e-13)  # full rank: the prior's rows are in J
    return np.sqrt(np.maximum(np.diag(cov)[:5], 0.0))


def identify(
    log: MeasuredLog,
    base: HydraulicParams,
    guess: Mapping[str, float] | None = None,
    settings: IdentificationSettings | None = None,
    source: str = "",
    unidentifiable: Mapping[str, str] | None = None,
    log_warnings: tuple[str, ...] = (),
) -> IdentifiedModel:
    """Fit the five parameters to ``log`` (see the module docstring).

    ``base`` holds the machine's specifications and the starting values of K, tau_p, c_v and
    K_Li; ``guess`` may override any starting value (m_eq defaults to Table 1's 14.8 t).
    ``unidentifiable`` names parameters the log cannot tell (name -> why): they are reported
    as not excited and kept at their specification whatever the fit gives. ``log_warnings``
    (what the caller knows is doubtful about the log, e.g. a position derived through another
    machine's kinematics) come first in the result's warnings.
    """
    from observer.linear_model import TABLE1_M_EQ_KG

    settings = settings or IdentificationSettings()
    if not (math.isfinite(log.sample_time_s) and log.sample_time_s > 0):
        raise IdentificationError(f"sample_time_s={log.sample_time_s!r} must be positive")
    start = default_guess(base, TABLE1_M_EQ_KG)
    start.update(dict(guess or {}))
    bad = [k for k in PARAMETER_NAMES if not (math.isfinite(start[k]) and start[k] > 0)]
    if bad:
        raise IdentificationError(f"starting values {bad} must be positive and finite")
    doubt = rest_pressure_doubt(log, base)
    if doubt is not None:
        log_warnings = (*log_warnings, doubt)
    refused: dict[str, int] = {}
    usable = usable_windows(log, base, settings, refused)
    if len(usable) < 3:
        w_s = _window_samples(log, settings) * log.sample_time_s
        why = ", ".join(f"{n} {reason}" for reason, n in refused.items()) or "the log is too short"
        with np.errstate(invalid="ignore"):
            x_lo, x_hi = np.nanmin(log.x_m), np.nanmax(log.x_m)
            p = np.concatenate([log.p_a_pa, log.p_b_pa])
            p_lo, p_hi = np.nanmin(p), np.nanmax(p)
        raise IdentificationError(
            f"the log has {len(usable)} usable windows of {w_s:g} s (need 3); refused: {why}. "
            f"The log's x spans {x_lo:.4g} to {x_hi:.4g} m (stroke {base.cylinder.stroke_m:g} m, "
            f"margin {settings.end_margin_m:g} m), its pressures {p_lo / 1e5:.4g} to "
            f"{p_hi / 1e5:.4g} bar (allowed {settings.pressure_min_pa / 1e5:g} to "
            f"{settings.pressure_max_pa / 1e5:g} bar): check the map's units and offsets, or "
            "record a longer log that moves the boom away from the end stops"
        )
    starts = spread_windows(usable, int(settings.max_windows))
    prob = _Problem(log, base, settings, starts)
    z0 = prob.pack(start, prob.nuis0)
    prob.prior = z0[:5].copy()
    prob.prior_sd = np.full(5, settings.prior_rel_sd)
    res, values, nuis, se_log, se_log_iid = _fit(prob, z0)
    why = dict(unidentifiable or {})
    # Excited: the residual's standard error and the log's own information both small.
    se_seen = np.maximum(se_log, information_se(res))
    excited = {
        k: bool(se_seen[i] <= settings.excited_rel_se) and k not in why
        for i, k in enumerate(PARAMETER_NAMES)
    }
    warnings = list(log_warnings) + [
        f"{k}: "
        + (
            why[k]
            if k in why
            else f"the log does not excite it (standard error {100 * se_seen[i]:.0f} % of its "
            "value, from the residual or from the log's information at the sensors' noise)"
        )
        + f"; kept at the specification's {start[k]:.4g} (the fit gave {values[k]:.4g})"
        for i, k in enumerate(PARAMETER_NAMES)
        if not excited[k]
    ]
    if len(starts) < len(usable):
        w_s = _window_samples(log, settings) * log.sample_time_s
        warnings.append(
            f"the log has {len(usable)} usable windows of {w_s:g} s; the fit used "
            f"{len(starts)} of them ({len(starts) * w_s:.0f} s of "
            f"{len(usable) * w_s:.0f} s), spread evenly over the whole log: raise "
            f"max_windows (identify --max-windows, now {settings.max_windows}) to use them all"
        )
    held = np.array([not excited[k] for k in PARAMETER_NAMES])
    if held.any() and not held.all():
        # Fit again with those held at the specification: the others were fitted beside
        # the values just discarded, and belong with the ones the model will carry.
        prob.prior_sd = np.where(held, HELD_PRIOR_SD, settings.prior_rel_sd)
        z1 = res.x.copy()
        z1[:5] = np.where(held, z0[:5], z1[:5])
        res, values, nuis, se_log, se_log_iid = _fit(prob, z1)
    if res.status <= 0:  # stopped at max_nfev: not a converged fit
        warnings.append(
            f"the fit stopped after {res.nfev} evaluations without converging ({res.message}); "
            "the values are its last iterate"
        )
    values = {k: values[k] if excited[k] else float(start[k]) for k in PARAMETER_NAMES}
    # an unexcited parameter is not identified: it has no standard error
    se = {
        k: values[k] * se_log[i] if excited[k] else math.nan for i, k in enumerate(PARAMETER_NAMES)
    }
    se_iid = {
        k: values[k] * se_log_iid[i] if excited[k] else math.nan
        for i, k in enumerate(PARAMETER_NAMES)
    }
    resid = (prob.simulate(values, nuis) - prob.y).reshape(-1, 4)
    rms = {
        name: float(np.sqrt(np.mean(resid[:, i] ** 2)))
        for i, name in enumerate(("disp_m3", "p_a_pa", "p_b_pa", "x_m"))
    }
    return IdentifiedModel(
        values=values,
        standard_errors=se,
        standard_errors_iid=se_iid,
        excited=excited,
        sample_time_s=log.sample_time_s,
        windows=prob.nw,
        samples=prob.nw * prob.W,
        rms_residual=rms,
        warnings=tuple(warnings),
        source=source,
    )


def read_model(path: str | Path) -> IdentifiedModel:
    """A MODEL.toml written by :meth:`IdentifiedModel.to_toml`; IdentificationError naming
    the file and what is wrong (one line)."""
    try:
        data = read_toml(path, "model")
    except ParameterFileError as exc:
        raise IdentificationError(str(exc)) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise IdentificationError(
            f"model {str(path)!r} is not a readable TOML file ({exc})"
        ) from None
    model = data.get("model")
    if data.get("format") != MODEL_FORMAT or not isinstance(model, dict):
        raise IdentificationError(
            f"model {str(path)!r} is not a {MODEL_FORMAT} file with a [model] table "
            "(write one with `skidsteer identify`)"
        )
    values: dict[str, float] = {}
    for k in PARAMETER_NAMES:
        v = model.get(k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise IdentificationError(
                f"model {str(path)!r}: [model] {k} = {v!r} must be a positive number "
                f"[{PARAMETER_UNITS[k]}]"
            )
        values[k] = float(v)
    try:
        model_hydraulics(HydraulicParams(), values)
    except (ValueError, KeyError) as exc:
        raise IdentificationError(f"model {str(path)!r}: {exc}") from None

    def table(name: str, default: float) -> dict[str, float]:
        t = data.get(name) if isinstance(data.get(name), dict) else {}
        out = {}
        for k in PARAMETER_NAMES:
            v = t.get(k, default)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise IdentificationError(
                    f"model {str(path)!r}: [{name}] {k} = {v!r} must be a number "
                    f"[{PARAMETER_UNITS[k]}]"
                )
            out[k] = float(v)
        return out

    ex = data.get("excited") if isinstance(data.get("excited"), dict) else {}
    for k, v in ex.items():
        if not isinstance(v, bool):
            raise IdentificationError(
                f"model {str(path)!r}: [excited] {k} = {v!r} must be true or false"
            )
    t = data.get("sample_time_s", 0.005)
    if isinstance(t, bool) or not isinstance(t, int | float) or not 0.0 < t <= 0.1:
        raise IdentificationError(
            f"model {str(path)!r}: sample_time_s = {t!r} must be a number in (0, 0.1] [s]"
        )
    fit = data.get("fit") if isinstance(data.get("fit"), dict) else {}
    notes = fit.get("warnings", [])
    if not isinstance(notes, list) or not all(isinstance(w, str) for w in notes):
        raise IdentificationError(
            f"model {str(path)!r}: [fit] warnings = {notes!r} must be a list of strings"
        )
    counts = {}
    for key in ("windows", "samples"):
        v = fit.get(key, 0)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise IdentificationError(
                f"model {str(path)!r}: [fit] {key} = {v!r} must be a whole number >= 0"
            )
        counts[key] = v
    return IdentifiedModel(
        values=values,
        standard_errors=table("standard_error", math.nan),
        standard_errors_iid=table("standard_error_iid", math.nan),
        excited={k: bool(ex.get(k, True)) for k in PARAMETER_NAMES},
        sample_time_s=float(t) if isinstance(t, int | float) else 0.005,
        windows=counts["windows"],
        samples=counts["samples"],
        warnings=tuple(notes),
        source=str(data.get("source", "")),
    )


def exact_values(hydraulics: HydraulicParams, m_eq_kg: float) -> dict[str, float]:
    """The five parameters of a known parameter set (for comparing a fit with its truth):
    ``hydraulics``' K, c_v, tau_p and lumped K_Li, and the given m_eq."""
    return default_guess(hydraulics, m_eq_kg)
