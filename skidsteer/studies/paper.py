"""The paper's results beside this project's, in one report (``skidsteer paper``).

Each result of Williamson & Ivantysynova (Eq. 1, Fig. 3, Table 1, Fig. 5, Eq. 24-25, Fig. 6)
and the two results beyond it (the predictive controller, the oscillation map) becomes rows of
four things: the paper's number (or its description of the figure), this project's, the
difference, and one sentence on why. Every number and figure comes from the library functions
the other commands use (``analyze``: observer.analysis; ``run``/``plot``/``score``:
simulation, plotting, scoring.score_arrays; ``compare``: evaluation.control_metrics;
``map``: design_map). Two helpers are this module's own because no command makes them: the
steady runs of Eq. 1 (the approach of tests/test_hydraulics.py) and a V_d step test on the
multibody truth, whose ringing gives the truth's own pressure resonance.

The report is deterministic: the same code, parameters and package versions give the same
bytes (no wall-clock value is written).
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import math
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np

from hydraulics.circuit import P_A, P_B, HydraulicParams
from skidsteer.records.atomic import atomic_target
from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import OPERATOR_SCENARIOS

PAPER = "Williamson & Ivantysynova, Pump mode prediction for four-quadrant velocity control"

#: Lead the paper's conclusion asks for: "40 ms or more of lead time is required".
REQUIRED_LEAD_S = 0.040

#: Effective bulk modulus that hardware supports, with sources (the Fig. 5 hardware set).
#: Upper end: the oil itself in rigid walls with no undissolved air (the project's 1.2 GPa);
#: nothing in the circuit is stiffer than its oil. Lower end: Merritt's design value for a real
#: circuit with hoses and some air, 100,000 psi = 0.69 GPa (H. E. Merritt, Hydraulic Control
#: Systems, Wiley 1967, section 2.3). Middle: the oil with the circuit's own 0.5 % entrained
#: air at the charge pressure (hydraulics.fluid.effective_bulk_modulus; Simscape's default).
MERRITT_EFFECTIVE_BULK_MODULUS_PA = 100_000 * 6894.757
HARDWARE_SOURCES = (
    "upper: the oil's own modulus (no part of the circuit is stiffer than its oil)",
    "middle: the oil with 0.5 % entrained air at the charge pressure "
    "(hydraulics.fluid.effective_bulk_modulus, Simscape Fluids' isothermal-liquid default)",
    "lower: 100,000 psi = 0.69 GPa, the effective modulus recommended for circuits with hoses "
    "and some air (H. E. Merritt, Hydraulic Control Systems, Wiley 1967, section 2.3); hose "
    "walls and air are the compliance (H. Mann, Ruhr-Universitaet Bochum course notes, "
    "'Equivalent bulk modulus': 'the major source of mechanical compliance is the hydraulic "
    "lines'; N. D. Manring, Hydraulic Control Systems, Wiley 2005)",
)


# -- resolution ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Resolution:
    """How much the report computes: the full report, or a reduced one for the test."""

    name: str
    #: (payload kg, start angle rad) of the truth step tests
    step_points: tuple[tuple[float, float], ...]
    #: boom angles per payload of the Fig. 5 uncertainty set (0, 300, 840 kg)
    band_angles: int
    compare_payloads_kg: tuple[float, ...]
    map_payloads_kg: tuple[float, ...]
    map_speeds: tuple[float, ...]
    #: the operator scenarios run (realistic sensors, seed 1) and their payloads
    operator_scenarios: tuple[str, ...] = OPERATOR_SCENARIOS
    operator_payloads_kg: tuple[float, ...] = (0.0, 160.0)


FULL = Resolution(
    "full",
    step_points=((0.0, -0.1), (300.0, -0.1), (840.0, -0.1), (300.0, 0.3)),
    band_angles=5,
    compare_payloads_kg=(0.0, 150.0, 400.0),
    map_payloads_kg=tuple(float(p) for p in range(0, 421, 30)),
    map_speeds=(0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
)
REDUCED = Resolution(
    "reduced",
    step_points=((300.0, -0.1),),
    band_angles=2,
    compare_payloads_kg=(0.0,),
    map_payloads_kg=(0.0, 400.0),
    map_speeds=(1.0,),
    operator_scenarios=("lower-step",),
    operator_payloads_kg=(0.0,),
)
RESOLUTIONS = {r.name: r for r in (FULL, REDUCED)}


# -- the report's structure -----------------------------------------------------------------------
@dataclass(frozen=True)
class Row:
    """One comparison: the paper's figure, this project's, their difference and why."""

    quantity: str
    paper: str
    project: str
    difference: str
    why: str
    command: str
    params_hash: str
    #: the project's number, for checks (finite)
    value: float


@dataclass
class Section:
    title: str
    intro: list[str] = field(default_factory=list)
    rows: list[Row] = field(default_factory=list)
    #: extra tables: (caption, header, rows)
    tables: list[tuple[str, list[str], list[list[str]]]] = field(default_factory=list)
    #: figures: (file name in the output directory, caption)
    figures: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class Report:
    resolution: str
    params_hash: str
    versions: dict[str, str]
    sections: list[Section]

    @property
    def rows(self) -> list[Row]:
        return [r for s in self.sections for r in s.rows]


def params_hash(params: RunParams) -> str:
    """12 hex digits of SHA-256 over every parameter (dotted name: value), sorted."""
    text = json.dumps(params.as_flat_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def report_versions() -> dict[str, str]:
    """skidsteer.records.run_file.package_versions() and matplotlib (it draws the figures)."""
    from skidsteer.records.run_file import package_versions

    out = dict(package_versions())
    try:
        out["matplotlib"] = importlib_metadata.version("matplotlib")
    except importlib_metadata.PackageNotFoundError:
        out["matplotlib"] = "not installed"
    return out


def _f(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def _span(lo: float, hi: float, fmt: str = ".1f") -> str:
    return f"{lo:{fmt}}-{hi:{fmt}}"


def _pct(project: float, paper: float) -> str:
    return f"{project - paper:+.3g} ({100.0 * (project - paper) / paper:+.0f} %)"


# -- Eq. 1: steady runs ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SteadyCase:
    label: str
    quadrant: int
    payload_kg: float
    disp_fraction: float
    phi0_rad: float
    overrides: tuple[tuple[str, float], ...] = ()


#: The cases of tests/test_hydraulics.py::test_steady_velocity_follows_eq1. Quadrant III needs
#: heavy viscous friction (DESIGN section 4 item 4: 18 kN s/m or more gives steady pumping
#: instead of a cycle); quadrant II (lifting an overrunning load) this boom cannot reach.
STEADY_CASES = (
    SteadyCase("I: lifting 500 kg", 1, 500.0, 0.5, -0.3),
    SteadyCase("IV: lowering 500 kg", 4, 500.0, -0.5, 0.7),
    SteadyCase(
        "III: lowering empty, c_v 150 kN s/m",
        3,
        0.0,
        -0.5,
        0.7,
        (("hydraulics.friction.viscous_n_s_m", 150000.0),),
    ),
)


def steady_velocity(
    case: SteadyCase,
    params: HydraulicParams,
    *,
    ramp_steps: int = 800,
    settle_steps: int = 1200,
    window_steps: int = 400,
) -> dict[str, float]:
    """Ramp the pump to a displacement, let the resonance settle, average over a window (1 ms
    steps on the multibody truth). Returns the mean velocity, displacement, dp and the share of
    the window spent in the case's quadrant."""
    from hydraulics.circuit import DISP, quadrant
    from skidsteer.machine.plant import Plant

    v_max = params.pump.displacement_max_m3
    target = case.disp_fraction * v_max
    rec = []
    with Plant(case.payload_kg, params, phi0_rad=case.phi0_rad, native=True) as plant:
        for k in range(ramp_steps):
            plant.step(target * (k + 1) / ramp_steps)
        for _ in range(settle_steps):
            plant.step(target)
        for _ in range(window_steps):
            plant.step(target)
            s = np.array(plant.state)
            dp = s[P_A] - s[P_B]
            rec.append(
                (plant.machine.cylinder_velocity_mps(), s[DISP], dp, int(quadrant(s[DISP], dp)))
            )
    v, disp, dp, quad = (np.array(c) for c in zip(*rec))
    return {
        "v_mps": float(v.mean()),
        "disp_m3": float(disp.mean()),
        "dp_pa": float(dp.mean()),
        "in_quadrant": float(np.mean(quad == case.quadrant)),
    }


def eq1_velocity(disp_m3: float, quadrant_number: int, params: HydraulicParams) -> float:
    """Eq. 1 with Eq. 9 (Q = n V, volumetric losses neglected, as the paper does)."""
    q = params.pump.speed_rev_s * disp_m3
    a_p, alpha = params.cylinder.piston_area_m2, params.cylinder.area_ratio
    return q / a_p if quadrant_number in (1, 4) else q / (alpha * a_p)


def section_eq1(progress: Callable[[str], None]) -> Section:
    sec = Section("Eq. 1: velocity in each quadrant (steady runs)")
    sec.intro.append(
        "Each run ramps the pump of the multibody truth to half displacement, settles 1.2 s and "
        "averages 0.4 s (the approach of tests/test_hydraulics.py). The paper's number is "
        "Eq. 1 with Eq. 9 at the displacement the pump reached. Quadrant II (lifting an "
        "overrunning load) does not occur on this boom: gravity always loads the cap side, so "
        "no steady run can hold it."
    )
    cmd = (
        "skidsteer paper (skidsteer.studies.paper.steady_velocity: tests/test_hydraulics.py's runs)"
    )
    results = {}
    hashes = {}
    for case in STEADY_CASES:
        progress(f"Eq. 1: {case.label}")
        rp = RunParams().with_overrides(dict(case.overrides))
        hashes[case.quadrant] = params_hash(rp)
        p = rp.hydraulics
        r = steady_velocity(case, p)
        results[case.quadrant] = r
        ideal = eq1_velocity(r["disp_m3"], case.quadrant, p)
        from observer.linear_model import lumped_leakage_m3_s_pa

        leak = lumped_leakage_m3_s_pa(p) * r["dp_pa"]
        area = p.cylinder.piston_area_m2 * (
            1.0 if case.quadrant in (1, 4) else p.cylinder.area_ratio
        )
        formula = "Q_A/A_p" if case.quadrant in (1, 4) else "Q_B/(alpha A_p)"
        sec.rows.append(
            Row(
                f"v in {case.label} [m/s]",
                f"{ideal:+.4f} (Eq. 1: {formula})",
                f"{r['v_mps']:+.4f} ({100 * r['in_quadrant']:.0f} % of the window in "
                f"{'I II III IV'.split()[case.quadrant - 1]})",
                f"{abs(r['v_mps']) - abs(ideal):+.4f} m/s in speed "
                f"({100 * (abs(r['v_mps']) / abs(ideal) - 1):+.1f} %)",
                f"volumetric losses Eq. 9 neglects: the pump's (cross-port, case drain) and the "
                f"seals' leakage at dp "
                f"{r['dp_pa'] / 1e5:.0f} bar is worth {abs(leak / area):.4f} m/s",
                cmd,
                params_hash(rp),
                r["v_mps"],
            )
        )
    p0 = HydraulicParams()
    iii, iv = results[3], results[4]
    ratio = (iii["v_mps"] / iii["disp_m3"]) / (iv["v_mps"] / iv["disp_m3"])
    sec.rows.append(
        Row(
            "speed per displacement, III / IV [-]",
            f"{1.0 / p0.cylinder.area_ratio:.4f} (1/alpha, Eq. 1-2)",
            f"{ratio:.4f}",
            _pct(ratio, 1.0 / p0.cylinder.area_ratio),
            "the two runs differ in dp and so in leakage; the quadrant, not the load, sets the "
            "area the pump flow divides by",
            cmd,
            f"{hashes[3]} / {hashes[4]}",  # the III and the IV run's
            ratio,
        )
    )
    return sec


# -- Fig. 3 -------------------------------------------------------------------------------------
def oscillation_figures(run: Any) -> dict[str, float]:
    """Frequency (from the truth's dp crossings), switches, dp range and velocity swing of a
    run (design_map.score_run's swing: on the lowering plateau)."""
    from observer.scoring import true_crossings
    from skidsteer.studies.design_map import score_run

    b = run.boom
    crossings = true_crossings(b["t_s"], b["dp_pa"])
    times = np.array([c.t_s for c in crossings])
    freq = (times.size - 1) / (2.0 * (times[-1] - times[0])) if times.size >= 3 else math.nan
    lowering = b["disp_cmd_m3"] < 0.0
    v = b["v_mps"][lowering] if lowering.any() else b["v_mps"]
    return {
        "frequency_hz": float(freq),
        "crossings": int(times.size),
        "switches": run.quadrant_switches(),
        "dp_min_pa": float(b["dp_pa"].min()),
        "dp_max_pa": float(b["dp_pa"].max()),
        "v_min_mps": float(v.min()),
        "v_max_mps": float(v.max()),
        "v_swing_mps": float(score_run(run)["v_swing_mps"]),
    }


def _plot_run(run: Any, out: Path, tmp: Path, title: str) -> None:
    """Record ``run`` (run_file.save_run) and draw it as `skidsteer plot` does."""
    from skidsteer.records.run_file import save_run
    from skidsteer.views.plotting import plot_recording

    mcap = tmp / f"{out.stem}.mcap"
    save_run(run, mcap)
    plot_recording(mcap, out, title=title)


def section_fig3(out: Path, tmp: Path, progress: Callable[[str], None]) -> Section:
    from skidsteer.run.simulation import simulate

    progress("Fig. 3: lower-fast, empty bucket")
    run = simulate("lower-fast", payload_kg=0.0)
    name = "fig3-lower-fast-0kg.png"
    _plot_run(run, out / name, tmp, "lower-fast, empty bucket (compare the paper's Fig. 3)")
    o = oscillation_figures(run)
    p = run.params.hydraulics
    v_iv = -eq1_velocity(p.pump.displacement_max_m3, 4, p)
    v_iii = -eq1_velocity(p.pump.displacement_max_m3, 3, p)
    cmd = "skidsteer run lower-fast --payload-kg 0 && skidsteer plot recordings/lower-fast_0kg.mcap"
    h = params_hash(run.params)
    sec = Section("Fig. 3: pump mode oscillation, lowering the empty bucket fast")
    sec.intro.append(
        "The paper's Fig. 3 is measured on the machine and its text gives no numbers: a limit "
        "cycle between pumping (III) and motoring (IV) while rapidly lowering the empty bucket, "
        "lasting until the displacement is reduced. Its Eq. 1 sets the ideal velocity jump."
    )
    sec.rows += [
        Row(
            "limit cycle",
            "III <-> IV cycle while lowering the empty bucket fast (figure only)",
            f"{o['switches']} III<->IV switches, {o['crossings']} dp zero crossings",
            "reproduced (count not given by the paper)",
            "nothing switches quadrants in the code: the cycle emerges from the circuit",
            cmd,
            h,
            float(o["switches"]),
        ),
        Row(
            "frequency [Hz]",
            "not stated (figure only)",
            f"{o['frequency_hz']:.2f}",
            "-",
            "half the rate of the truth's dp zero crossings; near the oil-spring resonance "
            "(Table 1: 6.5 Hz)",
            cmd,
            h,
            o["frequency_hz"],
        ),
        Row(
            "dp range [bar]",
            "not stated (figure only)",
            f"{o['dp_min_pa'] / 1e5:.0f} to {o['dp_max_pa'] / 1e5:+.0f}",
            "-",
            "bounded by the machine, not the 210 bar reliefs: the frame's compliance on its "
            "tyres and the pump's own limits (docs/circuit.md; the reliefs at 250 bar change "
            "nothing)",
            cmd,
            h,
            o["dp_max_pa"] - o["dp_min_pa"],
        ),
        Row(
            "velocity while lowering [m/s]",
            f"jumps by 1/alpha between {v_iv:.3f} (IV) and {v_iii:.3f} (III) at full "
            "displacement (Eq. 1)",
            f"{o['v_min_mps']:+.3f} to {o['v_max_mps']:+.3f}; swing on the plateau "
            f"{o['v_swing_mps']:.3f}",
            f"swing {o['v_swing_mps'] / abs(v_iii - v_iv):.1f} x the Eq. 1 jump",
            "the boom's mass keeps its speed through each switch, so the velocity overshoots "
            "both plateaus instead of sitting on them",
            cmd,
            h,
            o["v_swing_mps"],
        ),
    ]
    sec.figures.append((name, "lower-fast, empty bucket: p_A, p_B, dp and its prediction, v, V"))
    return sec


# -- Table 1 and Fig. 5 -------------------------------------------------------------------------
def _points(angles: int) -> tuple[Any, Any]:
    """The nominal point and the uncertainty points exactly as ``skidsteer analyze`` builds
    them (0, 300 and 840 kg over the lift range)."""
    from observer.linear_model import NOMINAL_PAYLOAD_KG, NOMINAL_PHI_RAD, LinearisationPoint
    from skidsteer.machine.multibody import Machine

    machine = Machine(NOMINAL_PAYLOAD_KG)
    lo, hi = machine.lift_range_rad()
    point = LinearisationPoint.from_kinematics(
        machine.operating_point(NOMINAL_PHI_RAD), payload_kg=NOMINAL_PAYLOAD_KG
    )
    points = []
    for m in (0.0, 300.0, 840.0):
        mc = Machine(m)
        points += [
            LinearisationPoint.from_kinematics(mc.operating_point(f), payload_kg=m)
            for f in np.linspace(lo, hi, angles)
        ]
    return point, points


def section_table1(report: dict[str, Any]) -> Section:
    from observer.linear_model import TABLE1_POLES, lumped_leakage_m3_s_pa

    sec = Section("Table 1: poles of G_p(s) at the nominal point")
    op = report["operating_point"]
    sec.intro.append(
        f"The linear model (Eq. 10-16) at the nominal point, 300 kg at 0.24 rad: m_eq "
        f"{op['m_eq_kg'] / 1e3:.2f} t, F_L {op['load_force_n'] / 1e3:.2f} kN (from MuJoCo)."
    )
    cmd = "skidsteer analyze --json"
    h = params_hash(RunParams())
    why = {
        "integrator": f"leakage ({lumped_leakage_m3_s_pa(RunParams().hydraulics):.3g} "
        "m^3/(s Pa) lumped: seal, cross-port and one line's case drain) moves the paper's pure "
        "integrator slightly into the left half plane",
        "pump dynamics": "tau_p = 30 ms is the paper's 5.3 Hz",
        "pressure resonance": "the parameter set was chosen to give 6.5 Hz at damping 0.05 "
        "(docs/DESIGN.md section 5); the m_eq from MuJoCo at this point is not exactly its 14.8 t",
    }
    for p in report["poles"]:
        f_ref, z_ref = TABLE1_POLES[p["mode"]]
        sec.rows.append(
            Row(
                f"{p['mode']}: frequency [Hz], damping [-]",
                f"{f_ref:g}, {z_ref:g}",
                f"{p['frequency_hz']:.3f}, {p['damping']:.3f}",
                f"{p['frequency_hz'] - f_ref:+.3f} Hz, {p['damping'] - z_ref:+.3f}",
                why[p["mode"]],
                cmd,
                h,
                p["frequency_hz"],
            )
        )
    return sec


def _band_rows(
    report: dict[str, Any], label: str, cmd: str, h: str, why: dict[str, str]
) -> list[Row]:
    from observer.analysis import PAPER_FIG5

    rows = []
    for key, name, fmt in (
        ("crossover_rad_s", "crossover [rad/s]", ".1f"),
        ("phase_lag_deg", "phase lag at crossover [deg]", ".0f"),
        ("delay_s", "equivalent delay [s]", ".3f"),
    ):
        lo, hi = report[key]
        plo, phi = PAPER_FIG5[key]
        rows.append(
            Row(
                f"{name}, {label}",
                _span(plo, phi, fmt),
                _span(lo, hi, fmt),
                f"{lo - plo:+{fmt}} / {hi - phi:+{fmt}}",
                why[key],
                cmd,
                h,
                float(hi),
            )
        )
    return rows


def hardware_bulk_modulus_factors(params: HydraulicParams) -> tuple[float, ...]:
    """The hardware set's K_eff / K_oil (see HARDWARE_SOURCES): Merritt's 0.69 GPa, the oil
    with its entrained air at the charge pressure, the oil."""
    from hydraulics.fluid import effective_bulk_modulus

    k = params.bulk_modulus_pa
    aerated = float(effective_bulk_modulus(params.charge.relief_setting_pa, params.fluid))
    return (MERRITT_EFFECTIVE_BULK_MODULUS_PA / k, aerated / k, 1.0)


@dataclass(frozen=True)
class Ringing:
    """A damped sinusoid fitted to a step response: natural frequency and damping."""

    frequency_hz: float
    damping: float
    rms_fit_pa: float


def fit_ringing(t_s: np.ndarray, y: np.ndarray, skip_s: float = 0.1) -> Ringing:
    """Fit y = a + b t + exp(-s t) (c cos w t + d sin w t) after ``skip_s`` (the pump's
    first-order transient, 3 tau_p, gone): natural frequency sqrt(s^2 + w^2) / 2 pi and damping
    s / sqrt(s^2 + w^2). The start value of w is the FFT peak of the detrended response."""
    from scipy.optimize import curve_fit

    sel = t_s >= t_s[0] + skip_s
    t, yy = t_s[sel] - t_s[sel][0], y[sel]
    trend = np.polyval(np.polyfit(t, yy, 1), t)
    spec = np.abs(np.fft.rfft((yy - trend) * np.hanning(t.size), 16 * t.size))
    freqs = np.fft.rfftfreq(16 * t.size, float(t[1] - t[0]))
    w0 = 2 * math.pi * float(freqs[1:][np.argmax(spec[1:])])
    amp = float(np.ptp(yy - trend)) / 2.0

    def model(tt: np.ndarray, a: float, b: float, s: float, w: float, c: float, d: float):
        return a + b * tt + np.exp(-s * tt) * (c * np.cos(w * tt) + d * np.sin(w * tt))

    popt, _ = curve_fit(model, t, yy, p0=[float(yy.mean()), 0.0, 1.0, w0, amp, 0.0], maxfev=20000)
    s, w = float(popt[2]), abs(float(popt[3]))
    wn = math.hypot(s, w)
    rms = float(np.sqrt(np.mean((model(t, *popt) - yy) ** 2)))
    return Ringing(wn / (2 * math.pi), s / wn, rms)


def truth_step_test(
    payload_kg: float,
    phi0_rad: float,
    params: HydraulicParams | None = None,
    *,
    disp_fraction: float = 0.4,
    step_fraction: float = 0.05,
    settle_steps: int = 2000,
    window_steps: int = 400,
) -> dict[str, Any]:
    """A small V_d step while lifting steadily on the multibody truth (1 ms steps), the
    stepped run minus an unstepped one from the same state (tests/test_linear_model.py's test),
    and the ringing fitted to the change of dp; beside it the paper-form linear model
    (Eq. 7-8 at mid-stroke) at the window's operating point, with the same fit to its step."""
    from observer.linear_model import LinearModel
    from skidsteer.machine.plant import step_window, window_point

    params = params or HydraulicParams()
    v_max = params.pump.displacement_max_m3

    def run(step: float) -> dict[str, np.ndarray]:
        return step_window(
            payload_kg, phi0_rad, disp_fraction, step, settle_steps, window_steps, params
        )

    base, stepped = run(0.0), run(step_fraction)
    t = 1e-3 * np.arange(1, window_steps + 1)
    d_dp = stepped["dp"] - base["dp"]
    truth = fit_ringing(t, d_dp)
    point = window_point(base, payload_kg)
    model = LinearModel.from_point(params, point)
    dm = model.discretise(1e-3)
    du = np.array([step_fraction * v_max, 0.0])
    lin = dm.propagate(np.zeros(4), np.tile(du, (window_steps, 1)))[1:] @ model.dp_row
    pole = next(r for r in model.gp_poles() if r.mode == "pressure resonance")
    return {
        "payload_kg": payload_kg,
        "phi_rad": point.phi_rad,
        "m_eq_kg": point.m_eq_kg,
        "truth": truth,
        "linear_fit": fit_ringing(t, lin),
        "linear_pole_hz": pole.frequency_hz,
        "linear_pole_damping": pole.damping,
        "step_dp_pa": float(np.max(np.abs(d_dp))),
    }


def _plot_bands(out: Path, params: Any, points: Any, factors: Any, nominal: Any) -> dict[str, str]:
    """Fig. 5's band over the landed and the hardware uncertainty sets, one PNG each."""
    from observer.analysis import UncertaintySet, plot_frequency_response

    names = {"landed": "fig5-band.png", "hardware": "fig5-band-hardware.png"}
    for key, fac in (("landed", None), ("hardware", factors)):
        u = (
            UncertaintySet.from_pairs(points)
            if fac is None
            else UncertaintySet.from_pairs(points, bulk_modulus_factors=fac)
        )
        with atomic_target(out / names[key]) as tmp:
            plot_frequency_response(
                nominal,
                u.models(params, nominal),
                str(tmp),
                title=f"G_p per pump flow over the {key} uncertainty set (paper Fig. 5)",
            )
    return names


def _truth_resonance(
    sec: Section, res: Resolution, params: Any, h: str, progress: Callable[[str], None]
) -> None:
    """The truth's own pressure resonance from step tests, beside the linear model's pole:
    three rows and the table of the step tests, added to ``sec``."""
    tests = []
    for payload, phi0 in res.step_points:
        progress(f"Fig. 5: truth step test, {payload:g} kg at {phi0:g} rad")
        tests.append(truth_step_test(payload, phi0, params))
    ratios = [t["truth"].frequency_hz / t["linear_pole_hz"] for t in tests]
    z_truth = [t["truth"].damping for t in tests]
    z_lin = [t["linear_pole_damping"] for t in tests]
    near = min(tests, key=lambda t: (abs(t["payload_kg"] - 300.0), abs(t["phi_rad"] - 0.24)))
    step_cmd = (
        "skidsteer paper (skidsteer.studies.paper.truth_step_test: 5 % V_max step lifting at 0.4)"
    )
    sec.rows += [
        Row(
            f"pressure resonance of the truth, {near['payload_kg']:g} kg at "
            f"{near['phi_rad']:.2f} rad [Hz]",
            "6.5 (Table 1, the paper's linear model)",
            f"{near['truth'].frequency_hz:.2f} (linear model at this point "
            f"{near['linear_pole_hz']:.2f})",
            f"{near['truth'].frequency_hz - 6.5:+.2f} Hz",
            "in the truth the low side's check valve is open, so that line is held by the "
            "charge accumulator, not by its own oil spring: one chamber's stiffness is missing "
            "and the resonance is lower than Eq. 13's",
            step_cmd,
            h,
            near["truth"].frequency_hz,
        ),
        Row(
            f"truth / linear model resonance over {len(tests)} points [-]",
            "1 (the paper validates its model by the observer's predictions only)",
            f"{min(ratios):.2f}-{max(ratios):.2f}",
            f"{min(ratios) - 1:+.2f} / {max(ratios) - 1:+.2f}",
            "the same missing low-side stiffness at every payload and angle (table below)",
            step_cmd,
            h,
            max(ratios),
        ),
        Row(
            "pressure resonance of the truth: damping [-]",
            "0.05 (Table 1)",
            f"{min(z_truth):.3f}-{max(z_truth):.3f} (linear model {min(z_lin):.3f}-"
            f"{max(z_lin):.3f} at the same points)",
            f"{min(z_truth) - 0.05:+.3f} / {max(z_truth) - 0.05:+.3f}",
            "measured, not modelled: the same fit applied to the linear model's own step "
            "recovers its pole (table below), so the difference is the truth's (check valves, "
            "accumulator, friction at the running speed)",
            step_cmd,
            h,
            max(z_truth),
        ),
    ]
    sec.tables.append(
        (
            "Truth step tests (change of dp after a 5 % V_max step, lifting at 0.4 V_max; "
            "damped sinusoid fitted after 0.1 s)",
            [
                "payload [kg]",
                "phi [rad]",
                "m_eq [t]",
                "step dp [bar]",
                "truth [Hz]",
                "truth damping",
                "fit RMS [bar]",
                "linear pole [Hz]",
                "linear damping",
                "linear step fit [Hz]",
            ],
            [
                [
                    f"{t['payload_kg']:g}",
                    f"{t['phi_rad']:.3f}",
                    f"{t['m_eq_kg'] / 1e3:.2f}",
                    f"{t['step_dp_pa'] / 1e5:.2f}",
                    f"{t['truth'].frequency_hz:.2f}",
                    f"{t['truth'].damping:.4f}",
                    f"{t['truth'].rms_fit_pa / 1e5:.3f}",
                    f"{t['linear_pole_hz']:.2f}",
                    f"{t['linear_pole_damping']:.4f}",
                    f"{t['linear_fit'].frequency_hz:.2f}",
                ]
                for t in tests
            ],
        )
    )


def section_fig5(
    out: Path, res: Resolution, progress: Callable[[str], None]
) -> tuple[Section, Section, dict[str, Any]]:
    """Fig. 5 (and, from the same analysis_report, Table 1 and Eq. 24-25)."""
    from observer.analysis import analysis_report
    from observer.linear_model import LinearModel

    progress("Table 1, Fig. 5, Eq. 24-25: observer.analysis")
    rp = RunParams()
    params = rp.hydraulics
    h = params_hash(rp)
    point, points = _points(res.band_angles)
    report = analysis_report(params, point, points)
    factors = hardware_bulk_modulus_factors(params)
    hardware = analysis_report(params, point, points, bulk_modulus_factors=factors)
    nominal = LinearModel.from_point(params, point)
    names = _plot_bands(out, params, points, factors, nominal)
    un = report["uncertainty"]
    sec = Section("Fig. 5: the frequency-response band over the uncertainty set")
    sec.intro.append(
        f"Uncertainty set of `skidsteer analyze`: m_eq {un['m_eq_kg'][0] / 1e3:.1f}-"
        f"{un['m_eq_kg'][1] / 1e3:.1f} t ({un['points']} operating points: 0, 300, 840 kg over "
        f"the lift range) x K_oil factors {un['bulk_modulus_factors']} x c_v factors "
        f"{un['friction_factors']} ({un['models']} models); the 5 ms sample delay counted; "
        "magnitude per pump flow against 1 bar/(L/min) (observer/analysis.py)."
    )
    sec.intro.append(
        "Hardware set: the same points and c_v factors, with the effective bulk modulus "
        + ", ".join(f"{f * params.bulk_modulus_pa / 1e9:.2f} GPa" for f in factors)
        + ". Sources: "
        + "; ".join(HARDWARE_SOURCES)
        + ". Nothing else is changed."
    )
    cmd = "skidsteer analyze --plot fig5.png --json"
    why_landed = {
        "crossover_rad_s": "above the resonance |M| ~ K_oil / w^2: the +-20 % K_oil and the "
        "lightest m_eq (empty bucket) raise the top above the paper's",
        "phase_lag_deg": "the lag at crossover is the resonance's 180 deg less the pump's and "
        "plus the sample's; higher crossovers add sample lag",
        "delay_s": "lag / crossover: the faster crossovers give the shorter delays",
    }
    sec.rows += _band_rows(report, "landed set", cmd, h, why_landed)
    why_hw = {
        "crossover_rad_s": "the lower end follows sqrt(K_eff); the top stays above 73 rad/s: "
        "it is set by the empty bucket's light m_eq at the oil's own modulus, not by K",
        "phase_lag_deg": "the softer oil moves the crossovers down where the sample delay adds "
        "less lag",
        "delay_s": "slower crossovers at the soft end lengthen the longest delay",
    }
    hw_cmd = (
        "skidsteer paper (observer.analysis.analysis_report, bulk-modulus factors "
        + ", ".join(f"{f:.3f}" for f in factors)
        + ")"
    )
    sec.rows += _band_rows(hardware, "hardware set", hw_cmd, h, why_hw)
    p_lo, p_hi = report["paper"]["crossover_rad_s"]
    hw_lo, hw_hi = hardware["crossover_rad_s"]
    # the landed set's softest K (factor 0.8) scaled by the sqrt(K) rule to the paper's low end
    k_needed = (p_lo / report["crossover_rad_s"][0]) ** 2 * 0.8 * params.bulk_modulus_pa
    sec.notes.append(
        f"Where the gap stays: the hardware set moves the lower crossover from "
        f"{report['crossover_rad_s'][0]:.1f} to {hw_lo:.1f} rad/s (paper {p_lo:g}) and the "
        f"upper from {report['crossover_rad_s'][1]:.1f} to {hw_hi:.1f} rad/s (paper {p_hi:g}). "
        "The nominal point alone gives the paper's upper end (73 rad/s); the operating points "
        "with the empty bucket, whose m_eq is about half the nominal point's, "
        "lie above it at any bulk modulus hardware supports. Reaching 41 rad/s would need "
        f"K_eff near {k_needed / 1e9:.2f} GPa "
        "by the sqrt(K) rule, below the sources above; no value was tuned to close either gap."
    )
    sec.figures += [
        (names["landed"], "landed uncertainty set (grey: the paper's crossover band)"),
        (names["hardware"], "hardware uncertainty set"),
    ]
    _truth_resonance(sec, res, params, h, progress)
    return section_table1(report), sec, report


# -- Eq. 24-25 ------------------------------------------------------------------------------------
def section_eq24(report: dict[str, Any]) -> Section:
    rob = report["robustness"]
    n = rob["horizon_steps"]
    sec = Section("Eq. 24-25: model error and the prediction-error bound")
    sec.intro.append(
        "Delta_A, Delta_B are the largest 2-norm errors of the discrete A, B over the "
        "uncertainty set, in scaled coordinates (full displacement, full-displacement speed, "
        "the 210 bar relief, A_p times it); the bound is Eq. 25 read with norms, every state at "
        "full scale (observer/analysis.py). 'Fixed model': one model for the whole set; "
        "'scheduled': the model follows the operating point, K_oil and c_v stay uncertain."
    )
    cmd = "skidsteer analyze --json (robustness)"
    h = params_hash(RunParams())
    for key, label in (("fixed_model", "fixed model"), ("scheduled", "scheduled")):
        r = rob[key]
        sec.rows += [
            Row(
                f"Delta_A, {label} [-]",
                "defined (Eq. 24), no value given",
                f"{r['delta_a']:.4f}",
                "-",
                "the m_eq spread dominates the fixed model; scheduling leaves K_oil and c_v",
                cmd,
                h,
                r["delta_a"],
            ),
            Row(
                f"Delta_B, {label} [-]",
                "defined (after Eq. 24), no value given",
                f"{r['delta_b']:.4f}",
                "-",
                "the load-force column of B scales with 1/m_eq",
                cmd,
                h,
                r["delta_b"],
            ),
            Row(
                f"bound at n = {n}, {label} [bar]",
                "Eq. 25, no value given",
                f"{r['bound_pa'][n] / 1e5:.1f}",
                "-",
                "a worst case over norms with every state at full scale: conservative by design",
                cmd,
                h,
                r["bound_pa"][n] / 1e5,
            ),
            Row(
                f"longest horizon for {r['tolerance_pa'] / 1e5:g} bar, {label} [ms]",
                "'Eq. 25 could be used to find the maximum prediction time'; the paper uses 30 ms",
                f"{1e3 * r['longest_horizon_s']:.0f} ({r['longest_horizon_steps']} samples)",
                f"{1e3 * r['longest_horizon_s'] - 30:+.0f} ms against the paper's 30 ms",
                "the norm bound is far more pessimistic than the observer's measured error",
                cmd,
                h,
                1e3 * r["longest_horizon_s"],
            ),
        ]
    return sec


# -- Fig. 6 -------------------------------------------------------------------------------------
def _ms(x: float | None) -> str:
    return "-" if x is None else f"{1e3 * x:.0f}"


def section_fig6(out: Path, tmp: Path, progress: Callable[[str], None]) -> Section:
    from skidsteer.run.scoring import score_arrays
    from skidsteer.run.simulation import simulate

    progress("Fig. 6: raise-lower, empty bucket")
    run = simulate("raise-lower", payload_kg=0.0)
    name = "fig6-raise-lower-0kg.png"
    _plot_run(run, out / name, tmp, "raise-lower, empty bucket (compare the paper's Fig. 6)")
    s = score_arrays(run.boom, run.observer, params=run.params)
    proj, paper = s["observer"], s["practitioner"]["paper_observer"]
    op = run.params.observer
    cmd = (
        "skidsteer run raise-lower --payload-kg 0 && "
        "skidsteer score recordings/raise-lower_0kg.mcap --json"
    )
    h = params_hash(run.params)
    sec = Section("Fig. 6: the observer on the duty cycle (raise, then lower quickly)")
    sec.intro.append(
        "One run of the simulated duty cycle with the empty bucket; both observers see the same "
        f"measured signals and are scored against the same {s['true_crossings']} true crossings "
        f"of the truth's dp (hysteresis {s['hysteresis_pa'] / 1e5:g} bar). Project form: "
        f"horizon {1e3 * op.horizon_s:.0f} ms, margin {op.alarm_margin_pa / 1e5:g} bar, "
        "debounced alarm, the low side on the charge line and the seal's Coulomb force in the "
        "model (docs/observer.md). Paper's form: 30 ms, margin 0, the plain alarm "
        "(`paper_observer` of `skidsteer score`). The paper's sentence to meet: '40 ms or more "
        "of lead time is required'."
    )

    def share(sc: dict[str, Any]) -> float:
        leads = [r["lead_s"] for r in sc["crossings"]]
        return float(np.mean([x is not None and x >= REQUIRED_LEAD_S - 1e-9 for x in leads]))

    first = {
        k: (min(v["first_lead_s"]) if v["first_lead_s"] else None)
        for k, v in (("proj", proj), ("paper", paper))
    }
    sec.rows += [
        Row(
            "lead of the first crossing [ms], project form",
            "> 50 (simulation), about 60 (machine)",
            _ms(first["proj"]),
            "-" if first["proj"] is None else f"{1e3 * first['proj'] - 50:+.0f} ms against 50",
            "the 50 ms horizon and 3 bar margin alarm before dp reaches zero",
            cmd,
            h,
            math.nan if first["proj"] is None else 1e3 * first["proj"],
        ),
        Row(
            "lead of the first crossing [ms], paper's form",
            "> 50 (simulation), about 60 (machine)",
            _ms(first["paper"]),
            "-" if first["paper"] is None else f"{1e3 * first['paper'] - 50:+.0f} ms against 50",
            "an accurate 30 ms predictor with margin 0 cannot alarm more than about 30 ms "
            "before the crossing plus the time dp already heads for zero",
            cmd,
            h,
            math.nan if first["paper"] is None else 1e3 * first["paper"],
        ),
    ]
    for label, sc in (("project form", proj), ("paper's form", paper)):
        sec.rows += [
            Row(
                f"median / shortest lead, every crossing [ms], {label}",
                ">= 40 required (conclusion)",
                f"{_ms(sc['lead_median_s'])} / {_ms(sc['lead_min_s'])}",
                "-"
                if sc["lead_median_s"] is None
                else f"median {1e3 * sc['lead_median_s'] - 40:+.0f} ms against 40",
                "inside the cycle the half period (about 75 ms) leaves little room before each "
                "crossing; the horizon bounds the lead",
                cmd,
                h,
                math.nan if sc["lead_median_s"] is None else 1e3 * sc["lead_median_s"],
            ),
            Row(
                f"crossings with >= 40 ms lead [%], {label}",
                "all (>= 40 ms required)",
                f"{100 * share(sc):.0f} (missed {sc['missed']}, false alarms {sc['false_alarms']})",
                f"{100 * share(sc) - 100:+.0f} points",
                "a lead longer than the horizon needs the prediction to cross early, which the "
                "margin buys and the paper's margin 0 does not",
                cmd,
                h,
                100 * share(sc),
            ),
        ]
    rows = []
    for a, b in zip(proj["crossings"], paper["crossings"], strict=True):
        rows.append(
            [
                f"{a['t_true_s']:.3f}",
                "down" if a["direction"] < 0 else "up",
                "yes" if a["graze"] else "",
                _ms(a["lead_s"]),
                _ms(b["lead_s"]),
            ]
        )
    sec.tables.append(
        (
            "Lead of every crossing (ms; '-' missed; graze: less than one horizon after the "
            "previous crossing)",
            ["t [s]", "dp goes", "graze", "project form", "paper's form"],
            rows,
        )
    )
    sec.figures.append((name, "raise-lower, empty bucket: dp, its prediction and the alarms"))
    return sec


# -- beyond the paper ---------------------------------------------------------------------------
def section_control(out: Path, res: Resolution, progress: Callable[[str], None]) -> Section:
    from skidsteer.run.simulation import simulate
    from skidsteer.studies.evaluation import control_metrics
    from skidsteer.views.plotting import plot_control_comparison

    sec = Section("Beyond the paper: the predictive controller")
    sec.intro.append(
        "The paper's future work: 'the proposed observer will be combined with a pressure and "
        "velocity control algorithm for pump-controlled actuation in four operating "
        "quadrants'. Here: baseline velocity control against the predictive controller on "
        "lower-fast (docs/control.md)."
    )
    pays = ",".join(f"{p:g}" for p in res.compare_payloads_kg)
    cmd = f"skidsteer compare lower-fast --payload-kg {pays}"
    h = params_hash(RunParams())
    runs: dict[float, dict[str, Any]] = {}
    for payload in res.compare_payloads_kg:
        progress(f"controller: lower-fast {payload:g} kg")
        m = {}
        for ctl in ("baseline", "predictive"):
            run = simulate("lower-fast", payload_kg=payload, controller=ctl)
            runs.setdefault(payload, {})[ctl] = run
            m[ctl] = {**control_metrics(run), "energy_j": run.summary()["energy_j"]}
        b, p = m["baseline"], m["predictive"]
        sec.rows += [
            Row(
                f"III<->IV switches, {payload:g} kg",
                "future work (no controller)",
                f"baseline {b['quadrant_switches']}, predictive {p['quadrant_switches']}",
                f"{p['quadrant_switches'] - b['quadrant_switches']:+d}",
                "the controller plans the displacement over the known future reference so the "
                "predicted dp keeps its sign",
                cmd,
                h,
                float(p["quadrant_switches"]),
            ),
            Row(
                f"lag behind the joystick, {payload:g} kg [s]",
                "< 0.1 s goes unnoticed by an operator",
                f"baseline {b['lag_s']:.3f}, predictive {p['lag_s']:.3f}",
                f"{p['lag_s'] - 0.1:+.3f} s against 0.1",
                "the 50 ms reference delay the observer needs is most of it",
                cmd,
                h,
                p["lag_s"],
            ),
            Row(
                f"pump energy in III / recovered motoring, {payload:g} kg [kJ]",
                "not given (energy recovery motivates DC actuation)",
                f"baseline {b['energy_j']['pump_shaft_quadrant_III_j'] / 1e3:.2f} / "
                f"{b['energy_j']['recovered_motoring_j'] / 1e3:.2f}, predictive "
                f"{p['energy_j']['pump_shaft_quadrant_III_j'] / 1e3:.2f} / "
                f"{p['energy_j']['recovered_motoring_j'] / 1e3:.2f}",
                "-",
                "without the cycle the pump does no work in III; the baseline's cycle pumps "
                "into III and motors part of it back in IV",
                cmd,
                h,
                p["energy_j"]["recovered_motoring_j"] / 1e3,
            ),
        ]
    name = "control-baseline-vs-predictive.png"
    with atomic_target(out / name) as tmp:
        plot_control_comparison(runs, tmp)
    sec.figures.append((name, "lower-fast: velocity with the delayed demand, dp, quadrant"))
    return sec


def section_map(out: Path, tmp: Path, res: Resolution, progress: Callable[[str], None]) -> Section:
    from skidsteer.run.scenarios import builtin
    from skidsteer.studies import design_map as dm

    spec = dm.MapSpec(builtin("lower-fast"), res.map_payloads_kg, res.map_speeds)
    progress(f"oscillation map: {len(spec.cells())} cells")
    result = dm.run_map(spec, tmp / "map.csv")
    bounds = dm.boundary(result)
    with atomic_target(out / "oscillation-map.png") as target:
        dm.plot_map(result, bounds, target)
    pays = f"{min(res.map_payloads_kg):g}:{max(res.map_payloads_kg):g}"
    if len(res.map_payloads_kg) > 1:
        pays += f":{res.map_payloads_kg[1] - res.map_payloads_kg[0]:g}"
    speeds = ",".join(f"{s:g}" for s in res.map_speeds)
    cmd = f"skidsteer map lower-fast --payload-kg {pays} --speed {speeds}"
    h = params_hash(RunParams())
    top = max(res.map_payloads_kg)

    def edge(b: dict[str, Any]) -> str:
        if not b["oscillating_cells"]:
            return "none oscillates"
        if not math.isfinite(b["boundary_kg"]):
            return f"beyond {top:g} kg"
        return f"stops at {b['boundary_kg']:g} kg"

    sec = Section("Beyond the paper: where the oscillation happens (design map)")
    sec.intro.append(
        "The paper: pump mode oscillation 'may be avoided or ameliorated by reducing cylinder "
        "velocity and/or seal friction, increasing static cylinder loads, and increasing the "
        "alpha ratio'. The map runs lower-fast over payload (the static load) x joystick speed "
        "for both controllers and marks a cell oscillating at 4 or more III<->IV switches "
        "(docs/design-map.md)."
    )
    base = [b for b in bounds if b["controller"] == "baseline"]
    full = max(base, key=lambda b: b["speed"])
    osc_speeds = [b["speed"] for b in base if b["oscillating_cells"]]
    pred_cells = dm.region_cells(result, "predictive")
    base_cells = dm.region_cells(result, "baseline")
    n = len(res.map_payloads_kg) * len(res.map_speeds)
    sec.rows += [
        Row(
            "baseline at full speed: payload where oscillation stops [kg]",
            "'increasing static cylinder loads' avoids it",
            edge(full),
            "-",
            "a heavier load widens the IV margin and lets gravity follow the ramp",
            cmd,
            h,
            float(full["boundary_kg"]) if math.isfinite(full["boundary_kg"]) else top,
        ),
        Row(
            "baseline: slowest speed that oscillates [fraction of full]",
            "'reducing cylinder velocity' avoids it",
            f"{min(osc_speeds):g}" if osc_speeds else "none in the grid",
            "-",
            "a slower command asks less acceleration than gravity can give in IV",
            cmd,
            h,
            float(min(osc_speeds)) if osc_speeds else 0.0,
        ),
        Row(
            "oscillating cells, baseline / predictive",
            "no controller (future work)",
            f"{base_cells} / {pred_cells} of {n}",
            f"{pred_cells - base_cells:+d}",
            "the predictive controller keeps the predicted dp from crossing",
            cmd,
            h,
            float(pred_cells),
        ),
    ]
    sec.tables.append(
        (
            "Boundary per speed",
            ["controller", "speed", "oscillating cells", "boundary"],
            [
                [b["controller"], f"{b['speed']:g}", str(b["oscillating_cells"]), edge(b)]
                for b in bounds
            ],
        )
    )
    sec.figures.append(("oscillation-map.png", "III<->IV switches over payload x speed"))
    return sec


# -- building and writing -----------------------------------------------------------------------
def section_operators(res: Resolution, progress: Callable[[str], None]) -> Section:
    """The operator scenarios (a step, a reversal, a wave, a restart, the top end stop) with
    realistic sensors: the observer's first-crossing lead beside the practitioner's alarms
    with the baseline controller, and the predictive controller's switches and lowest dp."""
    from skidsteer.run.scoring import score_arrays
    from skidsteer.run.sensors import sensor_overrides
    from skidsteer.run.simulation import simulate

    sec = Section("Beyond the paper: what operators do")
    sec.intro.append(
        "The paper lowers on ramps (Fig. 3, Fig. 6). Operators also step the joystick, reverse "
        "it, rock it, stop and restart, and lift into the end stop (README). Realistic sensors, "
        "seed 1; leads scored strictly (docs/observer.md); all seeds and payload classes: "
        "`python benchmarks/operator_table.py`."
    )
    ov = sensor_overrides("realistic")
    h = params_hash(RunParams().with_overrides(ov))
    for name in res.operator_scenarios:
        for payload in res.operator_payloads_kg:
            progress(f"operators: {name} {payload:g} kg")
            base = simulate(name, payload, overrides=ov, seed=1)
            pred = simulate(name, payload, overrides=ov, seed=1, controller="predictive")
            s = score_arrays(base.boom, base.observer, params=base.params)

            def first(a: dict[str, Any]) -> float | None:
                leads = [c["lead_s"] for c in a["crossings"] if c["first"] and not c["graze"]]
                return None if not leads or None in leads else min(leads)

            obs = first(s["observer"])
            others = ", ".join(
                f"{k} {'missed' if first(v) is None else _ms(first(v))}"
                for k, v in s["practitioner"].items()
            )
            cmd = f"skidsteer run {name} --payload-kg {payload:g} --sensors realistic --seed 1"
            sec.rows += [
                Row(
                    f"first-crossing lead, {name} {payload:g} kg [ms]",
                    "not run (ramps only)",
                    f"observer {'missed' if obs is None else _ms(obs)} ({others})",
                    "missed" if obs is None else f"{1e3 * obs - 40.0:+.0f} ms against 40",
                    "the observer predicts the known future plan; the practitioner's alarms "
                    "see dp only",
                    cmd + " (then skidsteer score)",
                    h,
                    0.0 if obs is None else 1e3 * obs,
                ),
                Row(
                    f"III<->IV switches / dp min, predictive, {name} {payload:g} kg",
                    "future work (no controller)",
                    f"baseline {base.quadrant_switches()} / "
                    f"{base.boom['dp_pa'].min() / 1e5:.1f} bar, predictive "
                    f"{pred.quadrant_switches()} / {pred.boom['dp_pa'].min() / 1e5:.1f} bar",
                    f"{pred.quadrant_switches() - base.quadrant_switches():+d} switches",
                    "a step asks for more acceleration than gravity gives the boom "
                    "(docs/control.md): from 160 kg the plan still dips into III",
                    cmd + " --controller predictive",
                    h,
                    float(pred.quadrant_switches()),
                ),
            ]
    return sec


def section_feedback(res: Resolution, progress: Callable[[str], None]) -> Section:
    """The paper's claim that feedback alone cannot stop the oscillation, measured: the
    practitioners' feedback controllers (:mod:`skidsteer.run.practitioners`) beside the
    baseline and the predictive controller on the operator scenarios (docs/controllers.md)."""
    from skidsteer.run.practitioners import CrossPortLeak, DpSlope, PressurePI
    from skidsteer.run.sensors import sensor_overrides
    from skidsteer.run.simulation import simulate
    from skidsteer.studies.evaluation import control_metrics

    sec = Section("Beyond the paper: feedback alone")
    sec.intro.append(
        "The paper: feedback control of the mode switch fails because 'the time delay between "
        "control input and output measurement is too long'. Here a cross-port leak (Merritt's "
        "damping rule), a PI on dp and the slope rule as a governor, each tuned by its rule, on "
        "the operator scenarios with realistic sensors, seed 1; all of them and lower-fast: "
        "`python benchmarks/controller_table.py` (docs/controllers.md)."
    )
    ov = sensor_overrides("realistic")
    h = params_hash(RunParams().with_overrides(ov))
    feedback = {"cross-port leak": CrossPortLeak, "PI on dp": PressurePI, "slope": DpSlope}
    for name in res.operator_scenarios:
        for payload in res.operator_payloads_kg:
            progress(f"feedback: {name} {payload:g} kg")
            m = {
                label: control_metrics(simulate(name, payload, ov, seed=1, controller=c()))
                for label, c in feedback.items()
            }
            for ctl in ("baseline", "predictive"):
                m[ctl] = control_metrics(simulate(name, payload, ov, seed=1, controller=ctl))
            best = min(feedback, key=lambda k: (m[k]["quadrant_switches"], -m[k]["dp_min_bar"]))
            gap = m[best]["quadrant_switches"] - m["predictive"]["quadrant_switches"]
            cells = ", ".join(
                f"{k} {v['quadrant_switches']} ({v['dp_min_bar']:.0f} bar, lag "
                f"{1e3 * v['lag_s']:.0f} ms)"
                for k, v in m.items()
            )
            sec.rows.append(
                Row(
                    f"III<->IV switches, feedback alone, {name} {payload:g} kg",
                    "feedback fails (the delay from input to measurement)",
                    cells,
                    f"best feedback ({best}) {gap:+d} against predictive",
                    "damping alone keeps switching; a PI on dp or the slope rule stay in IV "
                    "on ramps, waves and restarts, the PI by giving up speed, and not on a step",
                    f"skidsteer run {name} --payload-kg {payload:g} --sensors realistic --seed 1 "
                    f"--controller skidsteer.run.practitioners:{feedback[best].__name__}",
                    h,
                    float(m[best]["quadrant_switches"]),
                )
            )
    return sec


def build_report(
    out: str | Path,
    resolution: Resolution = FULL,
    progress: Callable[[str], None] | None = None,
) -> Report:
    """Compute every section, writing its figures into the directory ``out`` (which must
    exist); :func:`write_report` writes report.md and report.html from the result."""
    out = Path(out)
    say = progress or (lambda text: None)
    with tempfile.TemporaryDirectory(prefix="skidsteer-paper-") as tmp_name:
        tmp = Path(tmp_name)
        fig3 = section_fig3(out, tmp, say)  # first: a run, the cheapest thing to stop early
        sections = [section_eq1(say), fig3]
        table1, fig5, analysis = section_fig5(out, resolution, say)
        sections += [table1, fig5, section_eq24(analysis), section_fig6(out, tmp, say)]
        sections += [section_control(out, resolution, say), section_map(out, tmp, resolution, say)]
        sections.append(section_operators(resolution, say))
        sections.append(section_feedback(resolution, say))
    return Report(resolution.name, params_hash(RunParams()), report_versions(), sections)


def _header(report: Report) -> list[str]:
    versions = ", ".join(f"{k} {v}" for k, v in report.versions.items())
    return [
        f"Every result of {PAPER} (docs/DESIGN.md) beside this project's: the paper's number or "
        "its description of the figure, the project's, the difference and why. Each row names "
        "the command that makes its number and the hash of the parameter set it ran with "
        "(SHA-256 of `skidsteer params --json`'s values, 12 hex digits).",
        f"Generated by `skidsteer paper` (resolution: {report.resolution}). Default parameter "
        f"set: `{report.params_hash}`. Packages: {versions}.",
    ]


_ROW_HEADER = ["quantity", "paper", "project", "difference", "why", "command", "parameters"]


def _row_cells(r: Row) -> list[str]:
    return [r.quantity, r.paper, r.project, r.difference, r.why, r.command, r.params_hash]


def render_markdown(report: Report) -> str:
    def table(header: list[str], rows: Sequence[Sequence[str]]) -> list[str]:
        def cell(t: str) -> str:
            return t.replace("|", "\\|").replace("\n", " ")

        lines = ["| " + " | ".join(cell(h) for h in header) + " |"]
        lines.append("| " + " | ".join("---" for _ in header) + " |")
        lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
        return lines

    lines = ["# The paper beside this project", ""]
    for p in _header(report):
        lines += [p, ""]
    for s in report.sections:
        lines += [f"## {s.title}", ""]
        for p in s.intro:
            lines += [p, ""]
        lines += table(_ROW_HEADER, [_row_cells(r) for r in s.rows]) + [""]
        for p in s.notes:
            lines += [p, ""]
        for caption, header, rows in s.tables:
            lines += [f"{caption}:", ""] + table(header, rows) + [""]
        for name, caption in s.figures:
            lines += [f"![{caption}]({name})", ""]
    return "\n".join(lines)


def render_html(report: Report, out: str | Path) -> str:
    """The report as one HTML page, its PNG figures inlined (base64): openable offline."""
    out = Path(out)
    e = html.escape

    def table(header: list[str], rows: Sequence[Sequence[str]]) -> list[str]:
        parts = ["<table>", "<tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr>"]
        parts += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in rows]
        return parts + ["</table>"]

    body = ["<h1>The paper beside this project</h1>"]
    body += [f"<p>{e(p)}</p>" for p in _header(report)]
    for s in report.sections:
        body.append(f"<h2>{e(s.title)}</h2>")
        body += [f"<p>{e(p)}</p>" for p in s.intro]
        body += table(_ROW_HEADER, [_row_cells(r) for r in s.rows])
        body += [f"<p>{e(p)}</p>" for p in s.notes]
        for caption, header, rows in s.tables:
            body.append(f"<p>{e(caption)}:</p>")
            body += table(header, rows)
        for name, caption in s.figures:
            data = base64.b64encode((out / name).read_bytes()).decode("ascii")
            body.append(
                f'<figure><img alt="{e(caption)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{e(caption)}</figcaption></figure>"
            )
    style = (
        "body{font-family:sans-serif;max-width:75em;margin:auto;padding:1em}"
        "table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}"
        "th,td{border:1px solid #bbb;padding:0.2em 0.4em;vertical-align:top;text-align:left}"
        "img{max-width:100%}"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>The paper beside this project</title><style>{style}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


def write_report(report: Report, out: str | Path) -> tuple[Path, Path]:
    """report.md and report.html in ``out`` (atomic writes); returns their paths."""
    out = Path(out)
    md, page = out / "report.md", out / "report.html"
    with atomic_target(md) as tmp:
        tmp.write_text(render_markdown(report), encoding="utf-8")
    with atomic_target(page) as tmp:
        tmp.write_text(render_html(report, out), encoding="utf-8")
    return md, page


def make_report(
    out: str | Path, resolution: Resolution = FULL, progress: Callable[[str], None] | None = None
) -> Report:
    """:func:`build_report` then :func:`write_report`."""
    report = build_report(out, resolution, progress)
    write_report(report, out)
    return report


def stderr_progress(text: str) -> None:
    print(f"  {text}", file=sys.stderr, flush=True)


__all__ = [
    "FULL",
    "REDUCED",
    "RESOLUTIONS",
    "Report",
    "Resolution",
    "Row",
    "Section",
    "build_report",
    "fit_ringing",
    "make_report",
    "params_hash",
    "render_html",
    "render_markdown",
    "steady_velocity",
    "truth_step_test",
    "write_report",
]
