"""Commands for measured logs: ``import``, ``identify``, ``observe``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from skidsteer.cli.common import (
    UsageError,
    _check_output,
    _check_recording,
    _existing,
    _finite,
    _json_text,
    _naming,
    _read_model,
    _whole,
    parse_overrides,
)


def cmd_import(args: argparse.Namespace) -> int:
    from skidsteer.records.logs import LogError, import_log
    from skidsteer.run.params import RunParams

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
    from skidsteer.records.logs import (
        ANGLE_FROM_THIS_MACHINE,
        ANGLE_WARNING,
        COMMAND_SUBSTITUTED,
        DISPLACEMENT_SUBSTITUTED,
        LogError,
        measured_log,
    )
    from skidsteer.records.recording import read_recording
    from skidsteer.records.run_file import decode_metadata, run_params_of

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
    from skidsteer.records.atomic import atomic_target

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
    from skidsteer.records.logs import LogError, observe_recording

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


def add_parsers(sub: Any) -> None:
    """The commands' parsers, each next to its command's options."""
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
