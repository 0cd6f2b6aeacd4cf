r"""The simplified linear model of the lift function (paper Eq. 10-16) and its ZOH discretisation.

State, input and output (Eq. 11-12, SI units throughout):

====  ===========  ================================================================
 idx  name         meaning
====  ===========  ================================================================
  0   disp_m3      pump displacement V [m^3/rev] (the paper's cc/rev times 1e-6)
  1   v_mps        cylinder velocity v [m/s], positive extending (lifting)
  2   p_a_pa       cap-side pressure p_A incl. line A [Pa gauge]
  3   p_b_pa       rod-side pressure p_B incl. line B [Pa gauge]
====  ===========  ================================================================

u = V_d (displacement command, m^3/rev); y = (V, p_A, p_B); the load disturbance enters the
velocity row, d = (0, -F_L/m_eq, 0, 0) (Eq. 15, divided by m_eq like the rest of Eq. 3).

.. math::

    \dot x = F x + G u + d, \qquad y = C x                                   (Eq. 10)

    F = \begin{pmatrix}
        -1/\tau_p & 0 & 0 & 0 \\
        0 & -c_v/m_{eq} & A_p/m_{eq} & -\alpha A_p/m_{eq} \\
        n/C_{HA} & -A_p/C_{HA} & -K_{Li}/C_{HA} & K_{Li}/C_{HA} \\
        -\alpha n/C_{HB} & \alpha A_p/C_{HB} & K_{Li}/C_{HB} & -K_{Li}/C_{HB}
        \end{pmatrix}                                                     (Eq. 13)

Erratum (DESIGN section 5): Eq. 13 prints F[3,1] (1-based) as n; Eq. 5 gives n / C_HA. With the
correction the pressure-level mode is exactly uncontrollable from V_d when K_Li = 0 (left null
vector (0, 0, C_HA, C_HB / alpha)).

Only :mod:`hydraulics` (the parameter set) is imported here; the operating point (m_eq, F_L) is
supplied by the caller, who gets it from the multibody machine.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from hydraulics.charge import charge_capacitance
from hydraulics.circuit import HydraulicParams
from hydraulics.cylinder import chamber_volumes, hydraulic_capacitances_mid_stroke
from hydraulics.friction import friction_force

STATE_NAMES = ("disp_m3", "v_mps", "p_a_pa", "p_b_pa")
INPUT_NAMES = ("disp_cmd_m3", "load_force_n")
OUTPUT_NAMES = ("disp_m3", "p_a_pa", "p_b_pa")
N_STATES = len(STATE_NAMES)
DISP, VEL, P_A, P_B = range(N_STATES)

#: Observer sampling time T: "An observer sampling time of 5 ms ... was used" (paper, Validation).
DEFAULT_SAMPLE_TIME_S = 0.005

#: DESIGN section 5: the Table 1 parameter set has m_eq = 14.8 t.
TABLE1_M_EQ_KG = 14.8e3

#: The documented nominal operating point of this machine: 300 kg in the bucket, boom at
#: 0.24 rad (lift range about -0.50 to 0.90 rad, so mid-range). There the multibody model
#: (``skidsteer.Machine(300.0).operating_point(0.24)``) gives m_eq = 14.8 t (14.80 t with
#: models/skidsteer.xml of commit c3ccc2e; m_eq(phi) is flat there, 14.6-14.8 t from 0 to
#: 0.24 rad), so with the default HydraulicParams the poles reproduce Table 1 (checked by
#: tests/test_linear_model.py, which fails if the model drifts away from it).
NOMINAL_PAYLOAD_KG = 300.0
NOMINAL_PHI_RAD = 0.24

#: Table 1 of the paper: nominal poles of G_p(s), (frequency Hz, damping).
TABLE1_POLES = {
    "integrator": (0.0, 1.0),
    "pump dynamics": (5.3, 1.0),
    "pressure resonance": (6.5, 0.05),
}

#: Relative finite-difference step for the friction slope, in units of the tanh smoothing
#: velocity (central difference; relative error about the square of this).
_FRICTION_FD_STEP = 1e-3


class ModelError(ValueError):
    """An argument of the linear model is outside what the model can represent."""


@dataclass(frozen=True)
class LinearisationPoint:
    """Where the linear model is built: the multibody loads and, for labelling, the pose.

    ``m_eq_kg`` and ``load_force_n`` come from the multibody machine (Eq. 4 and the gravity
    load of Eq. 3/15, both cylinders together); ``velocity_mps`` is the cylinder velocity at
    which the seal friction is linearised (0: holding). ``extension_m`` (piston position from
    retracted) is only used if a model is asked for capacitances at the actual position instead
    of mid-stroke (Eq. 7-8).
    """

    m_eq_kg: float
    load_force_n: float
    velocity_mps: float = 0.0
    phi_rad: float | None = None
    payload_kg: float | None = None
    extension_m: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.m_eq_kg) and self.m_eq_kg > 0.0):
            raise ModelError(
                f"LinearisationPoint.m_eq_kg={self.m_eq_kg!r} must be a positive finite mass "
                "(take it from the machine: Machine(payload).operating_point(phi).m_eq_kg)"
            )
        for name in ("load_force_n", "velocity_mps"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ModelError(f"LinearisationPoint.{name}={value!r} must be finite")
        if self.extension_m is not None and not (
            math.isfinite(self.extension_m) and self.extension_m >= 0.0
        ):
            raise ModelError(
                f"LinearisationPoint.extension_m={self.extension_m!r} must be >= 0 "
                "(piston position from fully retracted) or None for mid-stroke"
            )

    @classmethod
    def from_kinematics(
        cls, op: object, *, payload_kg: float | None = None, velocity_mps: float = 0.0
    ) -> LinearisationPoint:
        """From any object with ``m_eq_kg``, ``load_force_n`` (and optionally ``phi_rad``,
        ``extension_m``), e.g. ``skidsteer.OperatingPoint``, without importing skidsteer."""
        return cls(
            m_eq_kg=float(op.m_eq_kg),  # type: ignore[attr-defined]
            load_force_n=float(op.load_force_n),  # type: ignore[attr-defined]
            velocity_mps=float(velocity_mps),
            phi_rad=_optional_float(getattr(op, "phi_rad", None)),
            payload_kg=_optional_float(payload_kg),
            extension_m=_optional_float(getattr(op, "extension_m", None)),
        )

    def as_dict(self) -> dict[str, float | None]:
        return asdict(self)


def _optional_float(value: object) -> float | None:
    return None if value is None else float(value)  # type: ignore[arg-type]


@dataclass(frozen=True)
class PoleRow:
    """One row of a Table-1 style pole table: s = -zeta w_n +- j w_n sqrt(1 - zeta^2)."""

    mode: str
    frequency_hz: float
    damping: float
    real_1_s: float
    imag_rad_s: float

    def as_dict(self) -> dict[str, float | str]:
        return asdict(self)


def lumped_leakage_m3_s_pa(params: HydraulicParams) -> float:
    """K_Li of Eq. 5-6 and 13: piston-seal leakage, the pump's cross-port leakage and one
    line's case drain.

    The truth has the first two as dp-driven flows between lines A and B (the pump one in
    :func:`hydraulics.pump.delivered_flow`) and the case drain as each line's own leak to tank,
    k_case p. At the model's operating point the low side stands on the charge pressure
    (its check valve holds it there and the charge pump makes up its case drain), so the
    high side's case drain varies with dp alone, as a cross-port leak would: K_Li = k_seal +
    k_cross + k_case is the truth's leakage seen by the pressure dynamics.
    """
    return (
        params.cylinder.internal_leakage_m3_s_pa
        + params.pump.cross_port_leakage_m3_s_pa
        + params.pump.case_drain_m3_s_pa
    )


def friction_slope_n_s_m(
    params: HydraulicParams, velocity_mps: float, p_a_pa: float = 0.0, p_b_pa: float = 0.0
) -> float:
    """c_v of Eq. 3: the seal-friction slope dF_f/dv linearised at ``velocity_mps``.

    At v = 0 the viscous coefficient alone is returned: the truth's Coulomb term is smoothed
    by tanh(v / v_C) with v_C = 0.5 mm/s, whose slope at zero (F_brk / v_C, about 5 MN s/m) is
    an artefact of the smoothing, not a damping a linear model should carry; a holding seal
    sticks instead. At v != 0 it is the true slope of
    :func:`hydraulics.friction.friction_force` (central difference), which is the viscous
    coefficient once |v| is well beyond the Stribeck velocity and can be lower (even negative)
    inside the Stribeck region.
    """
    if not math.isfinite(velocity_mps):
        raise ModelError(f"velocity_mps={velocity_mps!r} must be finite")
    fr = params.friction
    if velocity_mps == 0.0:
        return float(fr.viscous_n_s_m)
    h = _FRICTION_FD_STEP * fr.coulomb_velocity_mps
    hi = friction_force(velocity_mps + h, p_a_pa, p_b_pa, fr)
    lo = friction_force(velocity_mps - h, p_a_pa, p_b_pa, fr)
    return float((hi - lo) / (2.0 * h))


def hydraulic_capacitances(
    params: HydraulicParams,
    *,
    extension_m: float | None = None,
    low_side_on_charge: Literal["a", "b"] | None = None,
    charge_pressure_pa: float | None = None,
) -> tuple[float, float]:
    """C_HA, C_HB [m^3/Pa] of Eq. 5-6.

    Default: Eq. 7-8, constant at mid-stroke, C_H = (V_line + A H/2) / K_oil. With
    ``extension_m`` the truth's chamber volumes at that piston position are used instead
    (:func:`hydraulics.cylinder.chamber_volumes`, which include the port dead volume).

    ``low_side_on_charge`` is an extension beyond the paper. In the circuit (Fig. 1, DESIGN
    section 4) the low-pressure line is joined to the charge line by its pilot-opened check
    valve, so its pressure is held near charge pressure by the charge accumulator rather than
    by the oil spring of that line alone; "b" (quadrants I and IV, p_A high) or "a"
    (quadrants II and III) adds the charge-line capacitance C_L(p_L)
    (:func:`hydraulics.charge.charge_capacitance`, gas + oil, about 75 x C_HB at 22 bar) to that
    side. ``charge_pressure_pa`` defaults to the charge relief setting.
    """
    k_oil = params.bulk_modulus_pa
    if extension_m is None:
        c_a, c_b = hydraulic_capacitances_mid_stroke(params.cylinder, k_oil)
    else:
        vol_a, vol_b = chamber_volumes(np.float64(extension_m), params.cylinder)
        c_a, c_b = float(vol_a) / k_oil, float(vol_b) / k_oil
    if low_side_on_charge is None:
        return float(c_a), float(c_b)
    if low_side_on_charge not in ("a", "b"):
        raise ModelError(
            f"low_side_on_charge={low_side_on_charge!r} must be 'a', 'b' or None "
            "('b' while p_A is the high side: lifting or lowering a load, quadrants I/IV)"
        )
    p_l = params.charge.relief_setting_pa if charge_pressure_pa is None else charge_pressure_pa
    c_l = float(charge_capacitance(np.float64(p_l), params.charge, params.fluid))
    if low_side_on_charge == "a":
        return float(c_a + c_l), float(c_b)
    return float(c_a), float(c_b + c_l)


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class DiscreteModel:
    """x(k+1) = A x(k) + B u(k), y = C x (Eq. 17); u = (V_d, F_L), the load as a second input.

    Shapes: A (4, 4), B (4, 2), C (3, 4).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    sample_time_s: float

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of Eq. 17; ``x`` (..., 4), ``u`` (..., 2)."""
        return np.asarray(x) @ self.A.T + np.asarray(u) @ self.B.T

    def propagate(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """x(k), x(k+1), ..., x(k+n) for inputs u(k..k+n-1) of shape (n, 2) (Eq. 18)."""
        u = np.atleast_2d(np.asarray(inputs, dtype=float))
        if u.shape[-1] != self.B.shape[1]:
            raise ModelError(f"inputs have shape {u.shape}, expected (n, {self.B.shape[1]})")
        out = np.empty((u.shape[0] + 1, self.A.shape[0]))
        out[0] = x0
        for i in range(u.shape[0]):
            out[i + 1] = self.A @ out[i] + self.B @ u[i]
        return out


@dataclass(frozen=True)
class LinearModel:
    """The continuous linear model of Eq. 10-15 at one operating point.

    ``F`` (4, 4), ``G`` (4, 1) the V_d input (Eq. 14), ``G_load`` (4, 1) the load force input
    per newton, (0, -1/m_eq, 0, 0) (Eq. 15 / m_eq), ``C`` (3, 4) selecting y = (V, p_A, p_B)
    (Eq. 12). Build it with :meth:`from_params` or :meth:`from_point`.
    """

    F: np.ndarray
    G: np.ndarray
    G_load: np.ndarray
    C: np.ndarray
    point: LinearisationPoint
    c_ha_m3_pa: float
    c_hb_m3_pa: float
    c_v_n_s_m: float
    k_li_m3_s_pa: float
    tau_p_s: float
    speed_rev_s: float
    piston_area_m2: float
    area_ratio: float
    notes: tuple[str, ...] = field(default=())

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_params(
        cls,
        params: HydraulicParams,
        m_eq_kg: float,
        load_force_n: float,
        c_v_n_s_m: float | None = None,
        *,
        velocity_mps: float = 0.0,
        extension_m: float | None = None,
        low_side_on_charge: Literal["a", "b"] | None = None,
        charge_pressure_pa: float | None = None,
        k_li_m3_s_pa: float | None = None,
        phi_rad: float | None = None,
        payload_kg: float | None = None,
    ) -> LinearModel:
        """Eq. 13-15 from the circuit parameters and the multibody loads.

        A_p, alpha (Eq. 2), tau_p, n and K_oil come from ``params``; C_HA, C_HB from
        :func:`hydraulic_capacitances` (Eq. 7-8 at mid-stroke unless ``extension_m``);
        K_Li from :func:`lumped_leakage_m3_s_pa` unless given; c_v from
        :func:`friction_slope_n_s_m` at ``velocity_mps`` unless given.
        """
        point = LinearisationPoint(
            m_eq_kg=float(m_eq_kg),
            load_force_n=float(load_force_n),
            velocity_mps=float(velocity_mps),
            phi_rad=_optional_float(phi_rad),
            payload_kg=_optional_float(payload_kg),
            extension_m=_optional_float(extension_m),
        )
        return cls.from_point(
            params,
            point,
            c_v_n_s_m=c_v_n_s_m,
            use_extension=extension_m is not None,
            low_side_on_charge=low_side_on_charge,
            charge_pressure_pa=charge_pressure_pa,
            k_li_m3_s_pa=k_li_m3_s_pa,
        )

    @classmethod
    def from_point(
        cls,
        params: HydraulicParams,
        point: LinearisationPoint,
        *,
        c_v_n_s_m: float | None = None,
        use_extension: bool = False,
        low_side_on_charge: Literal["a", "b"] | None = None,
        charge_pressure_pa: float | None = None,
        k_li_m3_s_pa: float | None = None,
    ) -> LinearModel:
        """Like :meth:`from_params`, from a :class:`LinearisationPoint`.

        ``use_extension`` takes C_HA, C_HB at ``point.extension_m`` instead of mid-stroke.
        """
        if use_extension and point.extension_m is None:
            raise ModelError("use_extension=True needs point.extension_m (piston position)")
        a_p = params.cylinder.piston_area_m2
        alpha = params.cylinder.area_ratio
        n = params.pump.speed_rev_s
        tau = params.pump.tau_s
        m = point.m_eq_kg
        c_a, c_b = hydraulic_capacitances(
            params,
            extension_m=point.extension_m if use_extension else None,
            low_side_on_charge=low_side_on_charge,
            charge_pressure_pa=charge_pressure_pa,
        )
        k_li = lumped_leakage_m3_s_pa(params) if k_li_m3_s_pa is None else float(k_li_m3_s_pa)
        if not (math.isfinite(k_li) and k_li >= 0.0):
            raise ModelError(f"k_li_m3_s_pa={k_li!r} must be a finite conductance >= 0")
        c_v = (
            friction_slope_n_s_m(params, point.velocity_mps)
            if c_v_n_s_m is None
            else float(c_v_n_s_m)
        )
        if not math.isfinite(c_v):
            raise ModelError(f"c_v_n_s_m={c_v!r} must be finite")
        # Eq. 13, with the erratum F[2, 0] = n / C_HA (0-based; "F[3,1]" 1-based).
        F = np.array(
            [
                [-1.0 / tau, 0.0, 0.0, 0.0],
                [0.0, -c_v / m, a_p / m, -alpha * a_p / m],
                [n / c_a, -a_p / c_a, -k_li / c_a, k_li / c_a],
                [-alpha * n / c_b, alpha * a_p / c_b, k_li / c_b, -k_li / c_b],
            ]
        )
        G = np.array([[1.0 / tau], [0.0], [0.0], [0.0]])  # Eq. 14
        G_load = np.array([[0.0], [-1.0 / m], [0.0], [0.0]])  # Eq. 15 / m_eq, per newton
        C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        notes = []
        if low_side_on_charge is not None:
            notes.append(f"side {low_side_on_charge.upper()} includes the charge-line capacitance")
        if use_extension:
            notes.append(f"capacitances at extension {point.extension_m:.4f} m, not mid-stroke")
        return cls(
            F=_readonly(F),
            G=_readonly(G),
            G_load=_readonly(G_load),
            C=_readonly(C),
            point=point,
            c_ha_m3_pa=c_a,
            c_hb_m3_pa=c_b,
            c_v_n_s_m=c_v,
            k_li_m3_s_pa=k_li,
            tau_p_s=tau,
            speed_rev_s=n,
            piston_area_m2=a_p,
            area_ratio=alpha,
            notes=tuple(notes),
        )

    # -- the model --------------------------------------------------------------------------
    @property
    def disturbance(self) -> np.ndarray:
        """d = (0, -F_L / m_eq, 0, 0) (Eq. 15, in the velocity row), shape (4,)."""
        return self.G_load[:, 0] * self.point.load_force_n

    @property
    def dp_row(self) -> np.ndarray:
        """The output combination y_2 - y_3 = p_A - p_B as a row on x (Eq. 16), shape (4,)."""
        return np.array([0.0, 0.0, 1.0, -1.0])

    def derivative(self, x: np.ndarray, disp_cmd_m3: float | np.ndarray) -> np.ndarray:
        """dx/dt = F x + G V_d + d (Eq. 10); ``x`` (..., 4)."""
        u = np.asarray(disp_cmd_m3, dtype=float)
        return np.asarray(x) @ self.F.T + u[..., None] * self.G[:, 0] + self.disturbance

    def poles(self) -> np.ndarray:
        """Eigenvalues of F [1/s]: the roots of the characteristic equation of G_p (Eq. 16)."""
        return np.linalg.eigvals(self.F)

    def gp_poles(self) -> list[PoleRow]:
        """The poles as Table 1 lists them: one row per mode, sorted by frequency.

        The pump pole is -1/tau_p exactly (F is block triangular); a complex pair is the
        pressure resonance; the slowest remaining real pole is the pressure-level mode (the
        "integrator" of Table 1: exactly 0 when K_Li = 0). Damping of a pole at 0 is 1, as in
        Table 1.
        """
        lam = self.poles()
        i_pump = int(np.argmin(np.abs(lam + 1.0 / self.tau_p_s)))
        rows = [_pole_row("pump dynamics", lam[i_pump])]
        rest = np.delete(lam, i_pump)
        scale = max(float(np.max(np.abs(lam))), 1.0)
        complex_ = [s for s in rest if s.imag > 1e-9 * scale]
        real = sorted((s for s in rest if abs(s.imag) <= 1e-9 * scale), key=abs)
        for s in complex_:
            rows.append(_pole_row("pressure resonance", s))
        for i, s in enumerate(real):
            rows.append(_pole_row("integrator" if i == 0 else "real mode", complex(s.real, 0.0)))
        return sorted(rows, key=lambda r: r.frequency_hz)

    def transfer_dp(self, s: np.ndarray | complex) -> np.ndarray:
        """G_p(s) = (p_A(s) - p_B(s)) / V_d(s) = c_dp (sI - F)^-1 G [Pa/(m^3/rev)] (Eq. 16)."""
        s_arr = np.atleast_1d(np.asarray(s, dtype=complex))
        mats = s_arr[:, None, None] * np.eye(N_STATES) - self.F
        rhs = np.broadcast_to(self.G.astype(complex), (s_arr.size, N_STATES, 1))
        x = np.linalg.solve(mats, rhs)[..., 0]
        out = x @ self.dp_row
        return out if np.ndim(s) else out[0]

    def frequency_response_dp(self, omega_rad_s: np.ndarray, delay_s: float = 0.0) -> np.ndarray:
        """G_p(j w) exp(-j w T_d): Eq. 16 on the imaginary axis, optionally with a delay."""
        w = np.asarray(omega_rad_s, dtype=float)
        return self.transfer_dp(1j * w) * np.exp(-1j * w * delay_s)

    def discretise(self, sample_time_s: float = DEFAULT_SAMPLE_TIME_S) -> DiscreteModel:
        """Zero-order-hold discretisation with inputs u = (V_d, F_L) (Eq. 17).

        The paper treats the load disturbance as an additional input; so does B, whose second
        column is the ZOH image of G_load.
        """
        if not (math.isfinite(sample_time_s) and sample_time_s > 0.0):
            raise ModelError(f"sample_time_s={sample_time_s!r} must be positive")
        b_aug = np.hstack([self.G, self.G_load])
        # scipy.signal.cont2discrete's zero-order hold, its operations in its order (the same
        # bits) without importing scipy.signal (about a second)
        from scipy.linalg import expm

        n, m = self.F.shape[0], b_aug.shape[1]
        em_upper = np.hstack((self.F, b_aug))
        em_lower = np.hstack((np.zeros((m, n)), np.zeros((m, m))))
        ms = expm(sample_time_s * np.vstack((em_upper, em_lower)))[:n, :]
        a_d, b_d, c_d = ms[:, 0:n], ms[:, n:], self.C
        return DiscreteModel(_readonly(a_d), _readonly(b_d), _readonly(c_d), float(sample_time_s))

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary: matrices as nested lists, scalars, the operating point."""
        return {
            "F": self.F.tolist(),
            "G": self.G.tolist(),
            "G_load": self.G_load.tolist(),
            "C": self.C.tolist(),
            "state_names": list(STATE_NAMES),
            "input_names": list(INPUT_NAMES),
            "output_names": list(OUTPUT_NAMES),
            "c_ha_m3_pa": self.c_ha_m3_pa,
            "c_hb_m3_pa": self.c_hb_m3_pa,
            "c_v_n_s_m": self.c_v_n_s_m,
            "k_li_m3_s_pa": self.k_li_m3_s_pa,
            "tau_p_s": self.tau_p_s,
            "speed_rev_s": self.speed_rev_s,
            "piston_area_m2": self.piston_area_m2,
            "area_ratio": self.area_ratio,
            "operating_point": self.point.as_dict(),
            "notes": list(self.notes),
        }


def _pole_row(mode: str, s: complex) -> PoleRow:
    s = complex(s)
    w_n = abs(s)
    damping = 1.0 if w_n == 0.0 else -s.real / w_n
    return PoleRow(mode, w_n / (2.0 * math.pi), damping, s.real, abs(s.imag))


def pressure_level_left_vector(model: LinearModel) -> np.ndarray:
    """w = (0, 0, C_HA, C_HB / alpha): w^T F = 0 when K_Li = 0 (DESIGN section 5).

    w^T x is the oil volume stored by compression, counted so that flows matched by the
    cylinder (Q_A = A_p v, Q_B = alpha A_p v) leave it unchanged: the pressure-level mode.
    """
    return np.array([0.0, 0.0, model.c_ha_m3_pa, model.c_hb_m3_pa / model.area_ratio])


def pressure_level_pole_estimate_1_s(model: LinearModel) -> float:
    """Slow pole with leakage, -K_Li (1 - alpha)^2 / (alpha^2 C_HA + C_HB) (DESIGN section 5).

    First-order perturbation of the zero eigenvalue by K_Li (valid while the slow pole stays
    far below the pressure resonance).
    """
    a = model.area_ratio
    return -model.k_li_m3_s_pa * (1.0 - a) ** 2 / (a * a * model.c_ha_m3_pa + model.c_hb_m3_pa)
