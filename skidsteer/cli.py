"""The ``skidsteer`` command line.

Every bad argument ends with exit status 2 and one line on stderr naming the value and what is
allowed; no traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np


class UsageError(Exception):
    """A bad argument: reported in one line, exit status 2."""


# Help for the options several commands share, where a command gives none of its own.
_SHARED_HELP = {
    "--payload-kg": "payload in the bucket [kg], 0 to 1680 (default: the scenario's)",
    "--seed": "seed of the sensor noise (same seed, same bytes)",
    "--json": "print the result as JSON",
    "--out": "output path",
    "--set": "override a parameter NAME=VALUE (see `skidsteer params`); repeatable",
}


class _DefaultsFormatter(argparse.HelpFormatter):
    """Appends "(default: X)" where an option has a default worth saying (not None or False)
    and its help does not name it already."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            action.option_strings
            and "default" not in text
            and not any(default is v for v in (None, False, argparse.SUPPRESS))
        ):
            shown = (
                ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default)
                if isinstance(default, list)
                else default
            )
            text += f" (default: {shown})"
        return text


class _Parser(argparse.ArgumentParser):
    """Errors as UsageError (one line, exit 2); every option's help shows its default."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *names: Any, **kwargs: Any) -> argparse.Action:
        if "help" not in kwargs:
            kwargs["help"] = next((_SHARED_HELP[n] for n in names if n in _SHARED_HELP), None)
        return super().add_argument(*names, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _payload(text: str) -> float:
    from skidsteer.machine import validate_payload_kg

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number; allowed: 0 to 1680 kg"
        ) from None
    try:
        return validate_payload_kg(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _whole(lo: int, hi: int | None = None) -> Any:
    """An argparse type: a whole number from ``lo`` (to ``hi``), the error naming the range
    (argparse puts the option's name in front)."""
    allowed = f"{lo} to {hi}" if hi is not None else f"{lo} or more"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a whole number; allowed: {allowed}"
            ) from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{value}: allowed {allowed}")
        return value

    return parse


_points = _whole(9, 100)
_seed = _whole(0)


def parse_overrides(
    items: Sequence[str], flag: str = "--set"
) -> tuple[dict[str, float], float | None]:
    """``NAME=VALUE`` pairs -> (run-parameter overrides, scenario ramp or None)."""
    from skidsteer.params import RunParams

    base = RunParams()
    overrides: dict[str, float] = {}
    ramp: float | None = None
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(
                f"{flag} {item!r} is malformed; expected NAME=VALUE, NAME from `skidsteer params`"
            )
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"{flag} {item!r}: value {text!r} is not a number") from None
        if name == "scenario.ramp_s":
            ramp = value
            continue
        try:
            base.with_override(name, value)
        except KeyError as exc:
            raise UsageError(f"{flag} {item!r}: {exc.args[0]}") from None
        except ValueError as exc:
            raise UsageError(f"{flag} {item!r}: {exc}") from None
        overrides[name] = value
    return overrides, ramp


# -- subcommands ------------------------------------------------------------------------------
def cmd_info(args: argparse.Namespace) -> int:
    from hydraulics.circuit import HydraulicParams
    from skidsteer.machine import Machine, model_parameters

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
    from skidsteer.machine import model_parameters
    from skidsteer.params import RunParams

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
    from skidsteer import scenarios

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
        "\nor a TOML file: see skidsteer/scenarios.py for the keys; "
        "`--set scenario.ramp_s=0.15` changes a built-in's ramp"
    )
    return 0


def _check_output(
    path: Path, flag: str, suffix: str | None = None, written: Sequence[Path] = ()
) -> Path:
    """The checks every output gets before any work starts: its suffix; a parent that is an
    existing, writable directory (a file in its place is named as one); a target, and each
    file a stem expands to (``written``), that is not a directory."""
    import os

    if suffix is not None and path.suffix.lower() != suffix:
        raise UsageError(f"{flag} {str(path)!r} must end in {suffix}")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"{flag} {str(path)!r}: {str(parent)!r} is a file, not a directory")
    if not parent.is_dir():
        raise UsageError(f"{flag} {str(path)!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{flag} {str(path)!r}: directory {str(parent)!r} is not writable")
    _probe_directory(parent, path, flag)
    for target in (path, *written) if suffix is not None else written:
        if target.is_dir():
            raise UsageError(f"{flag}: {str(target)!r} is a directory, not a file")
    return path


def _check_recording(path: Path) -> None:
    """Refuse a damaged recording before any work (recording.verify_checksums), one line."""
    from skidsteer.recording import verify_checksums

    try:
        verify_checksums(path)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


@contextlib.contextmanager
def _naming(path: Path) -> Iterator[None]:
    """An OSError while writing ``path`` names it: a full disk's write error carries no file
    name, and "No space left on device" alone does not say which output failed."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None and not isinstance(exc, BrokenPipeError):
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise


def _probe_directory(parent: Path, path: Path, flag: str) -> None:
    """Create and remove an empty file in ``parent``: os.access answers from the permission
    bits, which root passes, so an immutable directory, a read-only overlay or a file system
    out of inodes would otherwise show only when the finished result is written."""
    import os
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        raise UsageError(
            f"{flag} {str(path)!r}: cannot create a file in {str(parent)!r} ({exc.strerror or exc})"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _scenario(name_or_path: str, ramp_s: float | None = None):
    """A built-in or TOML scenario, or a UsageError naming what is allowed."""
    from skidsteer import scenarios

    try:
        return scenarios.resolve(name_or_path, ramp_s)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _plant_overrides(items: Sequence[str] | None) -> dict[str, float]:
    from skidsteer.simulation import check_plant_overrides

    plant_overrides, _ = parse_overrides(items or [], flag="--plant-set")
    try:
        check_plant_overrides(plant_overrides)
    except ValueError as exc:
        raise UsageError(f"--plant-set: {exc}") from None
    return plant_overrides


MAX_RUN_STEPS = 10_000_000  # some 2 minutes of stepping and 1.7 GB of recording
MAX_RECORDING_BYTES = 2e9
RECORDING_BYTES_PER_STEP = 170.0  # measured: lower-fast, 3 s at 1 ms, 499 kB


def _check_run_size(sc, overrides: dict[str, float], allow_large: bool) -> None:
    """Refuse, before it starts, a run that would take hours or fill a disk (a mistyped
    timestep), naming its size and the flag that runs it anyway."""
    from skidsteer.simulation import run_params

    try:
        rp, _ = run_params(sc, overrides)
    except (ValueError, KeyError) as exc:
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    steps = sc.duration_s / rp.simulation.timestep_s
    size = steps * RECORDING_BYTES_PER_STEP
    if not allow_large and (steps > MAX_RUN_STEPS or size > MAX_RECORDING_BYTES):
        raise UsageError(
            f"{sc.name}: {sc.duration_s:g} s at timestep {rp.simulation.timestep_s:g} s is "
            f"{steps:.3g} steps and about {size / 1e9:.2g} GB of recording (limits "
            f"{MAX_RUN_STEPS:.0e} steps, {MAX_RECORDING_BYTES / 1e9:g} GB); --allow-large runs it"
        )


LONG_RUN_STEPS = 1e5  # a run longer than this (about 2 s of wall time) shows its progress


class _PROGRESS:
    """Whether a progress line is open on stderr (a message then starts a line of its own)."""

    open = False


def _run_progress(fraction: float) -> None:
    print(f"\r  {100 * fraction:3.0f} %", end="", file=sys.stderr, flush=True)
    _PROGRESS.open = True


def _progress(done: int, total: int) -> None:
    from skidsteer.evaluation import print_progress

    print_progress(done, total)
    _PROGRESS.open = done < total


def cmd_run(args: argparse.Namespace) -> int:
    from skidsteer.simulation import run_params, simulate

    overrides, ramp = parse_overrides(args.set or [])
    overrides = _with_sensors(args, overrides)
    plant_overrides = _plant_overrides(args.plant_set)
    sc = _scenario(args.scenario, ramp)
    if args.model:  # the observer and controller take the model; the machine keeps its own
        overrides, plant_overrides = _model_overrides(args.model, sc, overrides, plant_overrides)
    payload = args.payload_kg if args.payload_kg is not None else sc.payload_kg
    _check_run_size(sc, overrides, args.allow_large)  # first: a refused run makes no directory
    if args.out is None:
        out = Path("recordings") / f"{sc.name}_{payload:g}kg.mcap"
        out.parent.mkdir(parents=True, exist_ok=True)
    else:
        out = Path(args.out)
    _check_output(out, "--out", ".mcap")
    steps = sc.duration_s / run_params(sc, overrides)[0].simulation.timestep_s
    try:
        run = simulate(
            sc,
            payload_kg=payload,
            overrides=overrides,
            seed=args.seed,
            controller=args.controller,
            plant_overrides=plant_overrides,
            progress=_run_progress if steps > LONG_RUN_STEPS else None,
        )
        if steps > LONG_RUN_STEPS:
            print("\r  100 %", file=sys.stderr)
            _PROGRESS.open = False
    except (ValueError, KeyError) as exc:
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    from skidsteer.run_file import save_run

    with _naming(out):
        save_run(run, out)
    if args.view:
        from skidsteer.viewer import NoDisplayError, view_recording

        try:
            view_recording(out)
        except NoDisplayError as exc:
            raise UsageError(f"--view: {exc}") from None
    summary = {"path": str(out), **run.summary()}
    if args.json:
        print(_json_text(summary, indent=2))
    else:
        print(
            f"{out}: {summary['duration_s']:g} s in {summary['wall_s']:.2f} s wall "
            f"({summary['real_time_factor']}x real time), "
            f"{summary['quadrant_switches']} III<->IV switches, "
            f"dp {summary['dp_min_pa'] / 1e5:.1f} to {summary['dp_max_pa'] / 1e5:.1f} bar"
        )
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from skidsteer.atomic import atomic_target
    from skidsteer.plotting import plot_recording

    path = Path(args.path)
    if not path.is_file():
        raise UsageError(f"recording {str(path)!r} does not exist")
    out = _check_output(Path(args.out) if args.out else path.with_suffix(".png"), "--out", ".png")
    _check_recording(path)
    try:
        with _naming(out), atomic_target(out) as tmp:  # plot_recording writes in place
            plot_recording(path, tmp)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(out)
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from observer.analysis import UncertaintySet, analysis_report, plot_frequency_response
    from observer.linear_model import (
        NOMINAL_PAYLOAD_KG,
        NOMINAL_PHI_RAD,
        LinearisationPoint,
        LinearModel,
    )
    from skidsteer.machine import Machine

    overrides, _ = parse_overrides(args.set or [])
    from skidsteer.params import RunParams

    params = RunParams().with_overrides(overrides).hydraulics
    payload = NOMINAL_PAYLOAD_KG if args.payload_kg is None else args.payload_kg
    machine = Machine(payload)
    lo, hi = machine.lift_range_rad()
    phi = NOMINAL_PHI_RAD if args.phi_rad is None else args.phi_rad
    if not lo <= phi <= hi:
        raise UsageError(f"--phi-rad {phi!r} is outside the lift range [{lo:.4f}, {hi:.4f}] rad")
    point = LinearisationPoint.from_kinematics(machine.operating_point(phi), payload_kg=payload)
    from skidsteer.evaluation import uncertainty_points

    points = uncertainty_points()
    out = _check_output(Path(args.plot), "--plot", ".png") if args.plot else None
    report = analysis_report(params, point, points)
    if out is not None:
        from skidsteer.atomic import atomic_target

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


def _format_score(s: dict[str, Any]) -> str:
    first = s["first_lead_s"]
    med = s["lead_median_s"]
    mn = s["lead_min_s"]
    return (
        f"first {'/'.join(f'{1e3 * x:.0f}' for x in first) or '-'} ms, "
        f"median {'-' if med is None else f'{1e3 * med:.0f}'} ms, "
        f"min {'-' if mn is None else f'{1e3 * mn:.0f}'} ms, missed {s['missed']}, "
        f"false alarms {s['false_alarms']}, "
        + (
            "no prediction"
            if s["rms_error_pa"] is None
            else f"RMS {s['rms_error_pa'] / 1e5:.1f} bar, max {s['max_error_pa'] / 1e5:.1f} bar"
        )
    )


def cmd_score(args: argparse.Namespace) -> int:
    from skidsteer.evaluation import score_recording

    path = Path(args.path)
    if not path.is_file():
        raise UsageError(f"recording {str(path)!r} does not exist")
    if not 0.0 <= args.hysteresis_bar <= 50.0:
        raise UsageError(f"--hysteresis-bar {args.hysteresis_bar!r} outside [0, 50]")
    _check_recording(path)
    try:
        result = score_recording(path, hysteresis_pa=args.hysteresis_bar * 1e5)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(_json_text(result, indent=2))
        return 0
    if not result.get("truth", True):
        print(
            f"{path}: a measured log without multibody truth: crossings, leads and errors are "
            "against the log's own measured dp"
        )
    print(
        f"{path}: {result['true_crossings']} true crossings (hysteresis "
        f"{result['hysteresis_pa'] / 1e5:g} bar), horizon {result['horizon_s'] * 1e3:.0f} ms, "
        f"sensors {result['sensors']}"
    )
    print(f"  observer           {_format_score(result['observer'])}")
    for name, s in result["practitioner"].items():
        print(f"  {name:<18} {_format_score(s)}")
    for name, s in result["rms_baselines"].items():
        print(f"  {name:<18} RMS {s['rms_error_pa'] / 1e5:.1f} bar (the observer, other future)")
    return 0


MAX_PAYLOADS = 1000  # a sweep of 1000 payloads is some 10 minutes on two cores


def _payload_range(text: str) -> list[float]:
    """``M``, ``START:STOP:STEP`` (inclusive) or ``M1,M2,...``, at most MAX_PAYLOADS."""
    try:
        if "," in text:
            values = [float(p) for p in text.split(",") if p.strip()]
        elif ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if not (math.isfinite(start) and math.isfinite(stop) and step > 0 and stop >= start):
                raise argparse.ArgumentTypeError(
                    f"{text!r}: need finite START <= STOP and STEP > 0"
                )
            count = (stop - start) / step + 1  # counted before a tiny step builds the list
            if count > MAX_PAYLOADS:
                raise argparse.ArgumentTypeError(
                    f"{text!r} is {count:.3g} payloads; at most {MAX_PAYLOADS}"
                )
            values = list(np.arange(start, stop + 1e-9, step))
        else:
            values = [float(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected M, START:STOP:STEP or a comma list"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError(f"{text!r}: no payload given")
    if len(values) > MAX_PAYLOADS:
        raise argparse.ArgumentTypeError(f"{len(values)} payloads; at most {MAX_PAYLOADS}")
    return [_payload(str(v)) for v in values]


def cmd_sweep(args: argparse.Namespace) -> int:
    from skidsteer.batch import sweep
    from skidsteer.evaluation import plot_sweep, sweep_rows, write_csv
    from skidsteer.sensors import sensor_overrides

    overrides, ramp = parse_overrides(args.set or [])
    presets = args.sensors or [None]
    for preset in args.sensors or []:
        try:
            sensor_overrides(preset)
        except ValueError as exc:
            raise UsageError(f"--sensors: {exc}") from None
    if ramp is not None:
        raise UsageError("sweep takes no scenario.ramp_s; write a TOML scenario instead")
    plant_overrides = _plant_overrides(args.plant_set)
    _scenario(args.scenario)
    out = Path(args.out) if args.out else Path("recordings") / f"sweep_{Path(args.scenario).stem}"
    if not args.out:
        out.parent.mkdir(parents=True, exist_ok=True)  # the default place, as `run` makes it
    _check_output(out, "--out", written=[out.with_suffix(".csv"), out.with_suffix(".png")])
    rows = []
    for preset in presets:
        label = f", sensors {preset}" if preset else ""
        print(f"sweep {args.scenario}: {len(args.payload_kg)} payloads{label}", file=sys.stderr)
        results = sweep(
            args.scenario,
            args.payload_kg,
            {**sensor_overrides(preset), **overrides} if preset else overrides,
            seed=args.seed,
            progress=_progress,
            controller=args.controller,
            plant_overrides=plant_overrides,
        )
        rows += [{"sensors": preset, **r} if preset else r for r in sweep_rows(results)]
    with _naming(out.with_suffix(".csv")):
        write_csv(rows, out.with_suffix(".csv"))
    with _naming(out.with_suffix(".png")):
        plot_sweep(rows, out.with_suffix(".png"), f"{args.scenario}: lead time and error")
    if args.json:
        print(_json_text(rows, indent=2))
        return 0
    names = ("observer", "dp_threshold", "dp_slope", "paper_observer")
    prev = None
    print(
        f"{'payload':>8} {'cross':>5} | "
        + " | ".join(f"{n + ': first/med/min ms, miss, FA':<34}" for n in names)
    )
    for r in rows:
        if r.get("sensors") not in (None, prev):
            print(f"sensors: {r['sensors']}")
        prev = r.get("sensors")
        cells = [
            f"{r[n + '_first_lead_ms'] or '-'}/{r[n + '_median_lead_ms'] or '-'}"
            f"/{r[n + '_min_lead_ms'] or '-'}, {r[n + '_missed']}, {r[n + '_false_alarms']}"
            for n in names
        ]
        print(
            f"{r['payload_kg']:8.0f} {r['true_crossings']:5d} | "
            + " | ".join(f"{c:<34}" for c in cells)
        )
    print(f"wrote {out.with_suffix('.csv')} and {out.with_suffix('.png')}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from skidsteer.viewer import NoDisplayError, recording_to_rerun

    path = Path(args.path)
    if not path.is_file():
        raise UsageError(f"recording {str(path)!r} does not exist")
    if args.save is not None:
        out = Path(args.save)
        _check_output(out, "--save", ".rrd")
    _check_recording(path)
    try:
        with _naming(Path(args.save) if args.save is not None else path):
            saved = recording_to_rerun(path, rrd_path=args.save, spawn=args.save is None)
    except (NoDisplayError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    if saved is not None:
        print(saved)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from skidsteer.recording import read_recording

    path = Path(args.path)
    if not path.is_file():
        raise UsageError(f"recording {str(path)!r} does not exist")
    stem = Path(args.out) if args.out else path.with_suffix("")
    if args.out and (args.out.endswith(("/", os.sep)) or stem.is_dir()):
        stem = stem / path.with_suffix("").name  # into the directory, named after the file
    _check_output(
        stem,
        "--out",
        written=[stem.with_name(f"{stem.name}.{n}.csv") for n in ("boom", "observer")],
    )
    _check_recording(path)
    try:
        rec = read_recording(path)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    from contextlib import ExitStack

    from skidsteer.atomic import atomic_target

    written = []
    # Both files to temporary names first, renamed only when both are complete: a full disk
    # at the second leaves neither (and the old pair intact), not a new boom beside an old
    # observer file.
    with _naming(stem.parent / f"{stem.name}.*.csv"), ExitStack() as stack:
        for name, columns in (("boom", rec.boom), ("observer", rec.observer)):
            if not columns:
                continue
            out = stem.with_name(f"{stem.name}.{name}.csv")
            _write_columns_csv(columns, stack.enter_context(atomic_target(out)), name)
            written.append(str(out))
    print("\n".join(written))
    return 0


def _write_columns_csv(columns: dict[str, np.ndarray], out: Path, channel: str) -> None:
    """One column per signal (names carry their SI unit), in the signal table's order."""
    from skidsteer.signals import csv_columns

    names = csv_columns(columns, channel)  # type: ignore[arg-type]
    table = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(out, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")


def _number_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma list of numbers") from None
    if not values or any(not math.isfinite(v) or v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: need non-negative finite numbers")
    return values


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:g}"


def cmd_tradeoff(args: argparse.Namespace) -> int:
    from skidsteer.evaluation import write_csv
    from skidsteer.roc import plot_roc, roc_table
    from skidsteer.sensors import sensor_overrides

    overrides, _ = parse_overrides(args.set or [])
    for preset in args.sensors:
        try:
            sensor_overrides(preset)
        except ValueError as exc:
            raise UsageError(f"--sensors: {exc}") from None
    seeds = [int(v) for v in args.seeds]
    if any(v != w for v, w in zip(seeds, args.seeds)):
        raise UsageError(f"--seeds {args.seeds}: whole numbers")
    out = Path(args.out)
    if args.out == DEFAULT_TRADEOFF_OUT:
        out.parent.mkdir(parents=True, exist_ok=True)  # the default place, as `run` makes it
    _check_output(out, "--out", written=[out.with_suffix(".csv"), out.with_suffix(".png")])
    print("simulating the reference runs per sensor preset and seed", file=sys.stderr)
    rows = roc_table(args.sensors, seeds, overrides, progress=_progress)
    with _naming(out.with_suffix(".csv")):
        write_csv(rows, out.with_suffix(".csv"))
    with _naming(out.with_suffix(".png")):
        plot_roc(rows, out.with_suffix(".png"))
    if args.json:
        print(_json_text(rows, indent=2))
        return 0
    print(
        f"{'sensors':<10} {'alarm':<15} {'setting':>8} {'FA/min':>7} {'median':>7} "
        f"{'min':>6} {'first min':>9} {'missed':>6}"
    )
    for r in rows:
        print(
            f"{r['sensors']:<10} {r['alarm']:<15} {r['setting_bar']:6.1f}bar "
            f"{r['false_alarms_per_min']:7.2f} {_cell(r['lead_median_ms']):>7} "
            f"{_cell(r['lead_min_ms']):>6} {_cell(r['first_lead_min_ms']):>9} {r['missed']:>6}"
        )
    print(f"wrote {out.with_suffix('.csv')} and {out.with_suffix('.png')}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from skidsteer.simulation import simulate

    overrides, ramp = parse_overrides(args.set or [])

    sc = _scenario(args.scenario, ramp)
    if args.plot is not None:
        _check_output(Path(args.plot), "--plot", ".png")
    from skidsteer.evaluation import compare_controllers

    rows, nominal_runs = compare_controllers(
        sc, args.payload_kg, overrides, robustness=args.robustness, progress=_progress
    )
    if args.plot is not None:
        from skidsteer.plotting import plot_control_comparison

        if not nominal_runs:  # the robustness cases hold the nominal machine as "K1.0 f1.0"
            nominal_runs = {
                p: {c: simulate(sc, payload_kg=p, overrides=overrides, controller=c) for c in CTL}
                for p in args.payload_kg
            }
        with _naming(Path(args.plot)):
            plot_control_comparison(nominal_runs, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        print(_json_text(rows, indent=2))
        return 0
    print(
        f"{'case':<15} {'kg':>5} {'controller':<11} {'switches':>8} {'v p2p m/s':>9} "
        f"{'track %':>7} {'lag s':>6} {'t90 s':>6} {'dp min bar':>10} {'III pump kJ':>11} "
        f"{'recov. kJ':>9}"
    )
    for r in rows:
        e = r["energy_j"]
        print(
            f"{r['case']:<15} {r['payload_kg']:5.0f} {r['controller']:<11} "
            f"{r['quadrant_switches']:8d} {r['p2p_mps']:9.3f} {100 * r['tracking']:7.1f} "
            f"{r['lag_s']:6.3f} {r['t90_s']:6.2f} {r['dp_min_bar']:10.1f} "
            f"{e['pump_shaft_quadrant_III_j'] / 1e3:11.2f} {e['recovered_motoring_j'] / 1e3:9.2f}"
        )
    if any(math.isnan(r["lag_s"]) for r in rows):
        print("(nan: the scenario has no lowering; the figures are about lowering)")
    if args.robustness:
        pred = [r for r in rows if r["controller"] == "predictive"]
        base = {(r["case"], r["payload_kg"]): r for r in rows if r["controller"] == "baseline"}
        ratios = [
            r["p2p_mps"] / base[(r["case"], r["payload_kg"])]["p2p_mps"]
            for r in pred
            if base[(r["case"], r["payload_kg"])]["quadrant_switches"] >= 3
        ]
        print(
            f"predictive, worst of {len(pred)}: "
            f"switches {max(r['quadrant_switches'] for r in pred)}"
            f", lag {max(r['lag_s'] for r in pred):.3f} s"
            f", tracking {100 * max(r['tracking'] for r in pred):.1f} %"
            f", p2p / baseline {max(ratios, default=float('nan')):.3f} (where it oscillates)"
            f", dp min {min(r['dp_min_bar'] for r in pred):.1f} bar"
        )
    return 0


CTL = ("baseline", "predictive")
DEFAULT_TRADEOFF_OUT = "recordings/tradeoff"
# observer.linear_model's NOMINAL_PAYLOAD_KG and NOMINAL_PHI_RAD, written out so that building
# the parser imports no model (a test keeps the two equal).
ANALYZE_PAYLOAD_KG = 300.0
ANALYZE_PHI_RAD = 0.24


def _controller_arg(s: argparse.ArgumentParser) -> None:
    s.add_argument(
        "--controller",
        choices=CTL,
        default=None,
        help="velocity controller (default: the scenario's, else baseline)",
    )


def _sensors_arg(s: argparse.ArgumentParser) -> None:
    s.add_argument(
        "--sensors",
        choices=("ideal", "realistic"),
        default=None,
        help="sensor preset: ideal, or realistic noise and quantisation (see `skidsteer "
        "params`, sensors.*); --set sensors.* wins (default: the scenario's, else ideal)",
    )


def _with_sensors(args: argparse.Namespace, overrides: dict[str, float]) -> dict[str, float]:
    """The --sensors preset under the --set overrides."""
    from skidsteer.sensors import sensor_overrides

    preset = getattr(args, "sensors", None)
    return {**sensor_overrides(preset), **overrides} if preset else overrides


def _plant_set_arg(s: argparse.ArgumentParser) -> None:
    s.add_argument(
        "--plant-set",
        action="append",
        metavar="NAME=VALUE",
        help="change a hydraulics.* parameter of the machine only: the observer and the "
        "controller keep the nominal model (model error); repeatable",
    )


def cmd_map(args: argparse.Namespace) -> int:
    from skidsteer import design_map as dm

    overrides, ramp = parse_overrides(args.set or [])
    sc = _scenario(args.scenario, ramp)
    try:
        spec = dm.MapSpec(
            sc,
            tuple(args.payload_kg),
            tuple(dm.parse_grid(args.speed, "--speed")),
            tuple(dm.parse_vary(v) for v in args.vary or []),
            CTL if args.controller == "both" else (args.controller,),
            overrides,
            args.seed,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out) if args.out else Path("recordings") / f"map_{Path(args.scenario).stem}"
    if not args.out:
        out.parent.mkdir(parents=True, exist_ok=True)  # the default place, as `run` makes it
    try:
        paths = dm.map_paths(out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    _check_output(out, "--out", written=paths)
    try:
        with dm.open_executor(args.executor, args.workers) as executor:
            print(f"map {sc.name}: {len(spec.cells())} cells, table {paths[0]}", file=sys.stderr)
            result = dm.run_map(spec, paths[0], executor, _progress)
    except (ValueError, KeyError) as exc:  # a foreign or damaged table, an unknown executor
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    bounds = dm.write_map(result, out)
    if args.json:
        print(_json_text({"skipped": result.skipped, "boundary": bounds}, indent=2))
        return 0
    if result.skipped:
        print(f"{result.skipped} cells from the table, {result.ran} run", file=sys.stderr)
    for panel in spec.panels():
        for ctl in spec.controllers:
            rows = [b for b in bounds if b["panel"] == panel.label and b["controller"] == ctl]
            top = max(spec.payloads_kg)
            stops = ", ".join(
                f"{b['speed']:g}: "
                + (
                    "-"
                    if not b["oscillating_cells"]
                    else f"{b['boundary_kg']:g} kg"
                    if math.isfinite(b["boundary_kg"])
                    else f"> {top:g} kg"
                )
                for b in rows
            )
            n = sum(b["oscillating_cells"] for b in rows)
            print(
                f"{panel.label:<36} {ctl:<10} {n:4d}/{len(spec.payloads_kg) * len(rows)} "
                f"oscillate; stops at (speed: payload) {stops}"
            )
    print(f"wrote {paths[0]}, {paths[1]} and {paths[2]}")
    return 0


def _add_map_parser(sub: Any) -> None:
    s = sub.add_parser("map", help="where pump mode oscillation happens: payload x speed x design")
    s.add_argument("scenario", nargs="?", default="lower-fast", help="built-in name or FILE.toml")
    s.add_argument(
        "--payload-kg",
        type=_payload_range,
        default=_payload_range("0:840:20"),
        help="START:STOP:STEP or a comma list (default 0:840:20)",
    )
    s.add_argument(
        "--speed",
        default="0.2:1:0.1",
        help="fractions of the scenario's joystick command, 0.01 to 1: START:STOP:STEP or a "
        "comma list",
    )
    s.add_argument(
        "--vary",
        action="append",
        metavar="NAME=V1,V2,...",
        help="one panel per value of a design parameter (see `skidsteer params`), one "
        "parameter at a time; the controller's model follows the machine; repeatable",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--controller", choices=(*CTL, "both"), default="both", help="controller")
    s.add_argument(
        "--executor",
        default="threads",
        help="threads (here), processes, dask (a local cluster) or tcp://HOST:PORT (a Dask "
        "scheduler)",
    )
    s.add_argument(
        "--workers",
        type=_whole(1, 256),
        default=None,
        help="processes or Dask workers (default: one per CPU)",
    )
    s.add_argument(
        "--out",
        default=None,
        metavar="STEM",
        help="STEM.csv (the cells; an existing one is resumed), STEM.boundary.csv, STEM.png "
        "(default: recordings/map_SCENARIO)",
    )
    s.add_argument("--json", action="store_true", help="print the boundary as JSON")
    s.set_defaults(func=cmd_map)


def cmd_paper(args: argparse.Namespace) -> int:
    from skidsteer import paper

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a directory")
    if not out.exists():
        if not (out.parent if str(out.parent) else Path(".")).is_dir():
            raise UsageError(f"--out {str(out)!r}: directory {str(out.parent)!r} does not exist")
        out.mkdir()
    _check_output(out / "report.md", "--out", ".md", written=[out / "report.html"])
    resolution = paper.REDUCED if args.quick else paper.FULL
    print(f"paper report ({resolution.name} resolution) into {out}", file=sys.stderr)
    with _naming(out):
        report = paper.make_report(out, resolution, paper.stderr_progress)
    print(f"wrote {out / 'report.md'} and {out / 'report.html'} ({len(report.rows)} rows)")
    return 0


def _add_paper_parser(sub: Any) -> None:
    s = sub.add_parser("paper", help="every result of the paper beside this project's (report)")
    s.add_argument("--out", default="docs/paper", metavar="DIR", help="DIR/report.md, .html")
    s.add_argument("--quick", action="store_true", help="reduced resolution (as the test runs)")
    s.set_defaults(func=cmd_paper)


# -- measured logs: import, identify, observe -------------------------------------------------
def _existing(path_text: str, what: str) -> Path:
    path = Path(path_text)
    if not path.is_file():
        raise UsageError(f"{what} {path_text!r} does not exist")
    return path


def _read_model(path_text: str):
    from observer.identification import IdentificationError, read_model

    try:
        return read_model(_existing(path_text, "--model"))
    except IdentificationError as exc:
        raise UsageError(str(exc)) from None


def _model_overrides(
    path_text: str, sc: Any, overrides: dict[str, float], plant_overrides: dict[str, float]
) -> tuple[dict[str, float], dict[str, float]]:
    """``run --model``: the model's parameters for the observer and the controller (--set
    wins), the machine's own (the scenario's and --set's, or --plant-set) kept by pinning them
    as plant overrides."""
    from skidsteer.simulation import run_params

    try:
        nominal = run_params(sc, overrides)[0].as_flat_dict()
    except (ValueError, KeyError) as exc:
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    model = _read_model(path_text).overrides()
    plant = {k: float(nominal[k]) for k in model if k.startswith("hydraulics.")}
    return {**model, **overrides}, {**plant, **plant_overrides}


def cmd_import(args: argparse.Namespace) -> int:
    from skidsteer.logs import LogError, import_log
    from skidsteer.params import RunParams

    log = _existing(args.log, "log")
    _existing(args.map, "--map")
    overrides, ramp = parse_overrides(args.set or [])
    if ramp is not None:
        raise UsageError("import takes no scenario.ramp_s: a log has no scenario")
    try:
        params = RunParams().with_overrides(overrides)
    except (ValueError, KeyError) as exc:
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    out = _check_output(Path(args.out), "--out", ".mcap")
    if out.resolve() == log.resolve():  # an MCAP log replaced by its import: the log is lost
        raise UsageError(f"--out {args.out!r} is the log itself; name a new file")
    try:
        with _naming(out):
            summary = import_log(log, args.map, out, params)
    except LogError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(_json_text(summary, indent=2))
        return 0
    notes = "".join(f"; {n}" for n in summary["notes"])
    print(f"{out}: {summary['samples']} samples, {summary['duration_s']:.3f} s, no truth{notes}")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from observer.identification import IdentificationError, IdentificationSettings, identify
    from skidsteer.evaluation import run_params_of
    from skidsteer.logs import (
        ANGLE_FROM_THIS_MACHINE,
        ANGLE_WARNING,
        COMMAND_SUBSTITUTED,
        DISPLACEMENT_SUBSTITUTED,
        LogError,
        measured_log,
    )
    from skidsteer.recording import read_recording
    from skidsteer.run_file import decode_metadata

    path = _existing(args.path, "recording")
    out = _check_output(Path(args.out), "--out", ".toml")
    _check_recording(path)
    try:
        settings = IdentificationSettings(window_s=args.window_s, max_windows=args.max_windows)
        rec = read_recording(path)
        meta = decode_metadata(rec.metadata)
        log = measured_log(rec, meta)
        guess = {"m_eq_kg": args.m_eq_guess_kg} if args.m_eq_guess_kg is not None else None
        notes = meta.get("notes") or []
        lagless = [n for n in (DISPLACEMENT_SUBSTITUTED, COMMAND_SUBSTITUTED) if n in notes]
        why = {"tau_p_s": f"the pump's lag needs both V and V_d ({lagless[0]})"} if lagless else {}
        doubts = (ANGLE_WARNING,) if ANGLE_FROM_THIS_MACHINE in notes else ()
        model = identify(
            log,
            run_params_of(meta).hydraulics,
            guess,
            settings,
            path.name,
            unidentifiable=why,
            log_warnings=doubts,
        )
    except IdentificationError as exc:  # about the log's contents: name the log
        text = str(exc)
        raise UsageError(text if path.name in text else f"{path}: {text}") from None
    except (LogError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    from skidsteer.atomic import atomic_target

    with _naming(out), atomic_target(out) as tmp:
        tmp.write_text(model.to_toml(), encoding="utf-8")
    for w in model.warnings:
        print(f"skidsteer: warning: {w}", file=sys.stderr)
    if args.json:
        print(
            _json_text(
                {
                    "path": str(out),
                    "values": model.values,
                    "standard_errors": model.standard_errors,
                    "excited": model.excited,
                    "warnings": list(model.warnings),
                },
                indent=2,
            )
        )
        return 0
    window_s = model.samples / max(model.windows, 1) * model.sample_time_s
    print(f"{out}: {model.windows} windows of {window_s:g} s")
    for k, v in model.values.items():
        if model.excited[k]:
            print(f"  {k:<16} {v:12.5g} +- {model.standard_errors[k]:.3g}")
        else:
            print(f"  {k:<16} {v:12.5g}  (not excited: held at the specification)")
    return 0


def cmd_observe(args: argparse.Namespace) -> int:
    from observer.identification import IdentificationError
    from skidsteer.logs import LogError, observe_recording

    path = _existing(args.path, "recording")
    model = _read_model(args.model) if args.model else None
    out = _check_output(Path(args.out), "--out", ".mcap")
    if out.resolve() == path.resolve():
        raise UsageError(f"--out {args.out!r} is the input recording; name a new file")
    _check_recording(path)
    try:
        with _naming(out):
            summary = observe_recording(path, out, model, args.horizon)
    except (LogError, IdentificationError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(_json_text(summary, indent=2))
        return 0
    print(f"{out}: {summary['samples']} observer samples, {summary['alarms']} alarm episodes")
    return 0


def _add_log_parsers(sub: Any) -> None:
    s = sub.add_parser("import", help="a measured log (CSV or MCAP) as a recording, via a map")
    s.add_argument("log", help="LOG.csv or LOG.mcap")
    s.add_argument("--map", required=True, metavar="MAP.toml", help="columns, units, scales")
    s.add_argument("--out", required=True, help="recording path (.mcap)")
    s.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="the logged machine's specifications where they differ from this one's (e.g. "
        "hydraulics.cylinder.bore_m, hydraulics.pump.displacement_max_m3): recorded with the "
        "log, so identify and observe use them; repeatable",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_import)

    s = sub.add_parser("identify", help="fit the linear model's parameters to a recording")
    s.add_argument("path", help="RUN.mcap (imported or simulated)")
    s.add_argument("--out", required=True, metavar="MODEL.toml", help="model path (.toml)")
    s.add_argument(
        "--window-s",
        type=_finite,
        default=0.3,
        help="output-error window [s] (default 0.3, two resonance periods)",
    )
    s.add_argument(
        "--m-eq-guess-kg",
        type=_finite,
        default=None,
        help="starting value of m_eq [kg] (default: Table 1's 14.8 t)",
    )
    s.add_argument(
        "--max-windows",
        type=_whole(3, 100000),
        default=400,
        help="most windows fitted (a longer log: this many spread evenly over it, with a "
        "warning; default 400, about 2 minutes at 0.3 s)",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_identify)

    s = sub.add_parser("observe", help="run the observer offline over a recording's measurements")
    s.add_argument("path", help="RUN.mcap")
    s.add_argument(
        "--model",
        default=None,
        metavar="MODEL.toml",
        help="identified model (default: the recording's own parameters)",
    )
    s.add_argument(
        "--horizon",
        type=_whole(1, 100),
        default=None,
        help="prediction horizon [samples] (default: observer.horizon_steps)",
    )
    s.add_argument("--out", required=True, help="output recording (.mcap)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_observe)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="skidsteer", description=__doc__.splitlines()[0])
    from skidsteer import __version__

    p.add_argument("--version", action="version", version=f"skidsteer {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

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

    s = sub.add_parser("run", help="run a scenario headless and record it to MCAP")
    s.add_argument("scenario", help="built-in name (see `skidsteer scenarios`) or FILE.toml")
    s.add_argument("--payload-kg", type=_payload, default=None)
    s.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a parameter (see `skidsteer params`); repeatable",
    )
    _plant_set_arg(s)
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--out", default=None, help="recording path (.mcap)")
    s.add_argument(
        "--allow-large",
        action="store_true",
        help=f"run beyond {MAX_RUN_STEPS:.0e} steps or {MAX_RECORDING_BYTES / 1e9:g} GB recorded",
    )
    _controller_arg(s)
    s.add_argument(
        "--model",
        default=None,
        metavar="MODEL.toml",
        help="the observer's (and controller's) linear model, from `skidsteer identify`; the "
        "machine keeps its own parameters",
    )
    s.add_argument(
        "--view",
        action="store_true",
        help="send the finished run to a Rerun viewer (needs a display)",
    )
    s.add_argument("--json", action="store_true", help="print a JSON summary")
    _sensors_arg(s)
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("plot", help="Fig. 3-style plot of a recording (PNG)")
    s.add_argument("path", help="a recording (.mcap)")
    s.add_argument("--out", default=None)
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("compare", help="baseline against predictive control on a scenario")
    s.add_argument("scenario", nargs="?", default="lower-fast", help="built-in name or FILE.toml")
    s.add_argument("--payload-kg", type=_payload_range, default=_payload_range("0,75,150,400,840"))
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--plot", default=None, metavar="FILE.png", help="v, dp, quadrant per payload")
    s.add_argument(
        "--robustness",
        action="store_true",
        help="each payload over bulk modulus +-20 %% x seal friction +-30 %% in the machine "
        "only (the observer and controller keep the nominal model); worst case last",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_compare)

    s = sub.add_parser(
        "tradeoff",
        help="ROC: lead against false-alarm rate of the observer's alarm and a practitioner's "
        "alarms, per sensor preset",
    )
    s.add_argument(
        "--sensors",
        type=lambda t: [v for v in t.split(",") if v],
        default=["ideal", "realistic"],
        help="sensor presets, a comma list of ideal, realistic",
    )
    s.add_argument(
        "--seeds",
        type=_number_list,
        default=_number_list("1,2,3"),
        help="noise seeds of the realistic preset (comma list; ideal runs one)",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--out", default=DEFAULT_TRADEOFF_OUT, help="path stem for CSV and PNG")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_tradeoff)

    s = sub.add_parser("export", help="a recording's signals as CSV (for MATLAB, Excel, ...)")
    s.add_argument("path", help="a recording (.mcap)")
    s.add_argument(
        "--out",
        default=None,
        metavar="STEM",
        help="writes STEM.boom.csv (1 kHz) and STEM.observer.csv (default: next to the file; a "
        "directory, or a name ending in /: into it, named after the recording)",
    )
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("view", help="the recording on a Rerun timeline (3D boom + signals)")
    s.add_argument("path", help="a recording (.mcap)")
    s.add_argument(
        "--save",
        default=None,
        metavar="OUT.rrd",
        help="write a .rrd instead of opening the viewer (headless)",
    )
    s.set_defaults(func=cmd_view)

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

    s = sub.add_parser("score", help="score the observer and baselines of a recording")
    s.add_argument("path", help="a recording (.mcap)")
    s.add_argument(
        "--hysteresis-bar",
        type=_finite,
        default=2.0,
        help="band a true crossing must pass through (default 2 bar)",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_score)

    s = sub.add_parser("sweep", help="run and score a scenario over payloads")
    s.add_argument("scenario", help="built-in name (see `skidsteer scenarios`) or FILE.toml")
    s.add_argument(
        "--payload-kg",
        type=_payload_range,
        default=_payload_range("0:840:120"),
        help="START:STOP:STEP or a comma list (default 0:840:120)",
    )
    s.add_argument("--set", action="append", metavar="NAME=VALUE")
    s.add_argument("--seed", type=_seed, default=0)
    _controller_arg(s)
    _plant_set_arg(s)
    s.add_argument("--out", default=None, help="path stem for the CSV and PNG")
    s.add_argument("--json", action="store_true")
    s.add_argument(
        "--sensors",
        type=lambda t: [v for v in t.split(",") if v],
        default=None,
        help="sensor presets to sweep, a comma list of ideal, realistic (each gets its rows; "
        "default: the scenario's sensors)",
    )
    s.set_defaults(func=cmd_sweep)
    _add_map_parser(sub)
    _add_paper_parser(sub)
    _add_log_parsers(sub)
    return p


def _json_ready(value: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays unwrapped, a non-finite number as null (JSON
    has no NaN; it stands where a figure is undefined, such as a swing with no samples)."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_text(value: Any, **kw: Any) -> str:
    return json.dumps(_json_ready(value), allow_nan=False, **kw)


_LINE_BREAKS = re.compile("[\n\r\v\f\x1c-\x1e\x85\u2028\u2029]")


def _one_line(text: str) -> str:
    """``text`` with its line breaks escaped: an argument holding a newline (argparse quotes
    some values raw) must not split the one-line error."""
    return _LINE_BREAKS.sub(lambda m: repr(m.group())[1:-1], text)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(_one_line(f"skidsteer: error: {exc}"), file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:  # the writers remove their .partial files on the way out
        # on a line of its own, also when a progress line was being drawn
        print(("\n" if _PROGRESS.open else "") + "skidsteer: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a file system that refuses: one line, exit 2
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(_one_line(f"skidsteer: error: {exc.strerror or exc}{where}"), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
