"""Commands for runs and recordings: ``run``, ``plot``, ``export``, ``view``, ``score``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from skidsteer.cli.common import (
    _PROGRESS,
    MAX_RECORDING_BYTES,
    MAX_RUN_STEPS,
    UsageError,
    _check_output,
    _check_recording,
    _check_run_size,
    _controller_arg,
    _finite,
    _json_text,
    _model_overrides,
    _naming,
    _payload,
    _plant_overrides,
    _plant_set_arg,
    _scenario,
    _seed,
    _sensors_arg,
    _with_sensors,
    parse_overrides,
)

LONG_RUN_STEPS = 1e5  # a run longer than this (about 2 s of wall time) shows its progress


def _run_progress(fraction: float) -> None:
    _PROGRESS.open = True  # first: a signal may arrive as soon as the figure is out
    print(f"\r  {100 * fraction:3.0f} %", end="", file=sys.stderr, flush=True)


def cmd_run(args: argparse.Namespace) -> int:
    from skidsteer.run.simulation import run_params, simulate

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
    if args.view:  # before the run, not after it
        from skidsteer.views.viewer import display_available

        if not display_available():
            raise UsageError(
                "--view: no display (DISPLAY/WAYLAND_DISPLAY unset); run without --view and "
                "save an .rrd (skidsteer view RUN.mcap --save RUN.rrd)"
            )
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
    from skidsteer.records.run_file import save_run

    with _naming(out):
        save_run(run, out)
    if args.view:
        from skidsteer.views.viewer import NoDisplayError, view_recording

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
    from skidsteer.records.atomic import atomic_target
    from skidsteer.views.plotting import plot_recording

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


def _format_score(s: dict[str, Any]) -> str:
    first = s["first_lead_s"]
    med = s["lead_median_s"]
    mn = s["lead_min_s"]
    p10 = s.get("lead_p10_s")
    return (
        f"first {'/'.join(f'{1e3 * x:.0f}' for x in first) or '-'} ms, "
        f"median {'-' if med is None else f'{1e3 * med:.0f}'} ms, "
        f"10th percentile {'-' if p10 is None else f'{1e3 * p10:.0f}'} ms, "
        f"min {'-' if mn is None else f'{1e3 * mn:.0f}'} ms, missed {s['missed']}, "
        f"false alarms {s['false_alarms']} (+{s.get('shallow_alarms', 0)} before a real sign "
        "change), "
        + (
            "no prediction"
            if s["rms_error_pa"] is None
            else f"RMS {s['rms_error_pa'] / 1e5:.1f} bar, max {s['max_error_pa'] / 1e5:.1f} bar"
        )
    )


def cmd_score(args: argparse.Namespace) -> int:
    from skidsteer.studies.evaluation import score_recording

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


def cmd_view(args: argparse.Namespace) -> int:
    from skidsteer.views.viewer import NoDisplayError, recording_to_rerun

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
    from skidsteer.records.recording import read_recording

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

    from skidsteer.records.atomic import atomic_target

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


def _write_columns_csv(columns: dict[str, Any], out: Path, channel: str) -> None:
    """One column per signal (names carry their SI unit), in the signal table's order."""
    from skidsteer.signals import csv_columns

    names = csv_columns(columns, channel)  # type: ignore[arg-type]
    import numpy as np

    table = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(out, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")


def add_parsers(sub: Any) -> None:
    """The commands' parsers, each next to its command's options."""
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
