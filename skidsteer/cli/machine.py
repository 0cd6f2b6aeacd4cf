"""Commands about the machine and its model: ``info``, ``params``, ``scenarios``, ``analyze``."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from skidsteer.cli.common import (
    UsageError,
    _check_output,
    _finite,
    _json_text,
    _naming,
    _payload,
    _points,
    parse_overrides,
)


# -- subcommands ------------------------------------------------------------------------------
def cmd_info(args: argparse.Namespace) -> int:
    from hydraulics.circuit import HydraulicParams
    from skidsteer.machine.multibody import Machine, model_parameters

    machine = Machine(args.payload_kg)
    cyl = HydraulicParams().cylinder
    points = [op.as_dict() for op in machine.operating_points(args.points)]
    lo, hi = machine.lift_range_rad()
    info: dict[str, Any] = {
        "payload_kg": machine.payload_kg,
        "piston_area_m2": cyl.piston_area_m2,
        "area_ratio": cyl.area_ratio,
        "stroke_m": machine.stroke_m,
        "lift_range_rad": [lo, hi],
        "retracted_length_m": machine.retracted_length_m,
        "tyres": {r.name.removeprefix("model."): r.value for r in model_parameters(machine.model)},
        "operating_points": points,
    }
    if args.json:
        print(_json_text(info, indent=2))
        return 0
    print(f"Radial-lift skid-steer, payload {machine.payload_kg:g} kg")
    print(
        f"  lift cylinders: 2 x {cyl.bore_m * 1e3:.1f}/{cyl.rod_m * 1e3:.1f} mm, "
        f"A_p = {cyl.piston_area_m2 * 1e4:.2f} cm^2 (both), alpha = {cyl.area_ratio:.3f}, "
        f"stroke {machine.stroke_m:.3f} m"
    )
    print(f"  lift range: {lo:.4f} to {hi:.4f} rad ({math.degrees(hi - lo):.1f} deg)")
    t = info["tyres"]
    print(
        f"  on four tyres: {t['machine_mass_empty_kg']:.0f} kg empty, frame CoM x "
        f"{t['frame_com_x_m']:.2f} m, axles at {t['front_axle_x_m']:.2f} / "
        f"{t['rear_axle_x_m']:.2f} m; tyre {t['tyre_stiffness_n_per_m'] / 1e3:.0f} kN/m, "
        f"{t['tyre_damping_n_s_per_m'] / 1e3:.2f} kN s/m each"
    )
    machine.pose(lo)
    loads = machine.tyre_forces_n()
    print(
        f"  parked, boom lowered: front {2 * loads[0] / 1e3:.2f} kN, rear "
        f"{2 * loads[2] / 1e3:.2f} kN, heave {machine.frame_heave_m() * 1e3:.2f} mm, "
        f"pitch {math.degrees(machine.frame_pitch_rad()):.3f} deg"
    )
    print(
        f"  {'phi [rad]':>10} {'x [m]':>8} {'dphi/dx':>13} {'J_D':>11} {'m_eq MuJoCo':>12} "
        f"{'m_eq Eq.4':>10} {'F_L [kN]':>9}\n"
        f"  {'':>10} {'':>8} {'[rad/m]':>13} {'[kg m^2]':>11} {'[kg]':>12} {'[kg]':>10}"
    )
    for p in points:
        print(
            f"  {p['phi_rad']:10.4f} {p['extension_m']:8.4f} {p['dphi_dx_rad_per_m']:13.4f} "
            f"{p['j_d_kg_m2']:11.1f} {p['m_eq_kg']:12.1f} {p['m_eq_eq4_kg']:10.1f} "
            f"{p['load_force_n'] / 1e3:9.3f}"
        )
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from skidsteer.machine.multibody import model_parameters
    from skidsteer.run.params import RunParams

    rows = RunParams().rows() + model_parameters()
    if args.json:
        print(
            _json_text(
                [
                    {
                        "name": r.name,
                        "value": r.value,
                        "unit": r.unit,
                        "source": r.source,
                        "allowed": r.allowed,
                    }
                    for r in rows
                ],
                indent=2,
            )
        )
        return 0
    width = max(len(r.name) for r in rows)
    for r in rows:
        print(f"{r.name:<{width}}  {r.value:<12.6g} {r.unit:<14} {r.source}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from skidsteer.run import scenarios

    items = []
    for name in scenarios.names():
        sc = scenarios.builtin(name)
        items.append(
            {
                "name": name,
                "description": sc.description,
                "duration_s": sc.duration_s,
                "ramp_s": sc.ramp_s,
                "start_fraction": sc.start_fraction,
            }
        )
    if args.json:
        print(_json_text(items, indent=2))
        return 0
    for it in items:
        ramp = f", ramp {it['ramp_s']:g} s" if it["ramp_s"] is not None else ""
        print(f"{it['name']:<12} {it['duration_s']:5.1f} s{ramp:<14}  {it['description']}")
    print(
        "\nor a TOML file: see skidsteer/run/scenarios.py for the keys; "
        "`--set scenario.ramp_s=0.15` changes a built-in's ramp"
    )
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from observer.analysis import UncertaintySet, analysis_report, plot_frequency_response
    from observer.linear_model import (
        NOMINAL_PAYLOAD_KG,
        NOMINAL_PHI_RAD,
        LinearisationPoint,
        LinearModel,
    )
    from skidsteer.machine.multibody import Machine

    overrides, _ = parse_overrides(args.set or [])
    from skidsteer.run.params import RunParams

    params = RunParams().with_overrides(overrides).hydraulics
    payload = NOMINAL_PAYLOAD_KG if args.payload_kg is None else args.payload_kg
    machine = Machine(payload)
    lo, hi = machine.lift_range_rad()
    phi = NOMINAL_PHI_RAD if args.phi_rad is None else args.phi_rad
    if not lo <= phi <= hi:
        raise UsageError(f"--phi-rad {phi!r} is outside the lift range [{lo:.4f}, {hi:.4f}] rad")
    point = LinearisationPoint.from_kinematics(machine.operating_point(phi), payload_kg=payload)
    from skidsteer.studies.evaluation import uncertainty_points

    points = uncertainty_points()
    out = _check_output(Path(args.plot), "--plot", ".png") if args.plot else None
    report = analysis_report(params, point, points)
    if out is not None:
        from skidsteer.records.atomic import atomic_target

        nominal = LinearModel.from_point(params, point)
        with _naming(out), atomic_target(out) as tmp:  # it writes in place
            plot_frequency_response(
                nominal, UncertaintySet.from_pairs(points).models(params, nominal), str(tmp)
            )
    if args.json:
        print(_json_text(report, indent=2))
        return 0
    print(
        f"Linear model at payload {payload:g} kg, phi {phi:.3f} rad: "
        f"m_eq {point.m_eq_kg / 1e3:.2f} t, F_L {point.load_force_n / 1e3:.2f} kN"
    )
    print(f"  {'mode':<20} {'frequency [Hz]':>15} {'damping':>8}")
    for p in report["poles"]:
        print(f"  {p['mode']:<20} {p['frequency_hz']:15.3f} {p['damping']:8.3f}")
    c, ph, dl = report["crossover_rad_s"], report["phase_lag_deg"], report["delay_s"]
    print(
        f"  crossover {c[0]:.1f}-{c[1]:.1f} rad/s, phase lag {ph[0]:.0f}-{ph[1]:.0f} deg, "
        f"delay {dl[0]:.3f}-{dl[1]:.3f} s (with the 5 ms sample delay; paper: 41-73 rad/s, "
        "161-173 deg, 0.041-0.069 s)"
    )
    ph0, dl0 = report["phase_lag_without_sample_delay_deg"], report["delay_without_sample_delay_s"]
    print(
        f"  without the sample delay: phase lag {ph0[0]:.0f}-{ph0[1]:.0f} deg, "
        f"delay {dl0[0]:.3f}-{dl0[1]:.3f} s"
    )
    return 0


# observer.linear_model's NOMINAL_PAYLOAD_KG and NOMINAL_PHI_RAD, written out so that building
# the parser imports no model (a test keeps the two equal).
ANALYZE_PAYLOAD_KG = 300.0


ANALYZE_PHI_RAD = 0.24


def add_parsers(sub: Any) -> None:
    """The commands' parsers, each next to its command's options."""
    s = sub.add_parser("info", help="machine data and operating points over the lift range")
    s.add_argument(
        "--payload-kg",
        type=_payload,
        default=0.0,
        help="payload in the bucket [kg], 0 to 1680 (default: 0, the empty bucket)",
    )
    s.add_argument(
        "--points",
        type=_points,
        default=9,
        metavar="N",
        help="operating points over the lift range (9-100)",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_info)
    s = sub.add_parser("params", help="every parameter of a run with unit and source")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_params)
    s = sub.add_parser("scenarios", help="the built-in scenarios")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_scenarios)
    s = sub.add_parser("analyze", help="the linear model: Table 1 poles, Fig. 5 band, Eq. 24-25")
    s.add_argument(
        "--payload-kg",
        type=_payload,
        default=None,
        help=f"payload in the bucket [kg], 0 to 1680 (default: {ANALYZE_PAYLOAD_KG:g}, the "
        "nominal design point, where the model reproduces the paper's Table 1; `info` shows "
        "the empty bucket)",
    )
    s.add_argument(
        "--phi-rad",
        type=_finite,
        default=None,
        help=f"boom angle of the operating point [rad] (default: {ANALYZE_PHI_RAD:g}, "
        "mid-range, the nominal design point)",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--plot", default=None, help="write a Fig. 5-style PNG")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_analyze)
