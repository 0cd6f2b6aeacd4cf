"""The command line's shared parts: the parser that reports one line and exit 2, the argument
types, the output and size checks every command makes before it starts, progress and JSON."""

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

from skidsteer.run.budget import (  # noqa: F401 (the limits, for the commands' help)
    MAX_RECORDING_BYTES,
    MAX_RUN_STEPS,
    BudgetError,
    check_budget,
)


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
    from skidsteer.machine.multibody import validate_payload_kg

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
    from skidsteer.run.params import RunParams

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


def _check_output(
    path: Path, flag: str, suffix: str | None = None, written: Sequence[Path] = ()
) -> Path:
    """The checks every output gets before any work starts: its suffix; a parent that is an
    existing, writable directory (a file in its place is named as one); a target, and each
    file a stem expands to (``written``), that is not a directory."""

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
    from skidsteer.records.recording import verify_checksums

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
    from skidsteer.run import scenarios

    try:
        return scenarios.resolve(name_or_path, ramp_s)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _plant_overrides(items: Sequence[str] | None) -> dict[str, float]:
    from skidsteer.run.simulation import check_plant_overrides

    plant_overrides, _ = parse_overrides(items or [], flag="--plant-set")
    try:
        check_plant_overrides(plant_overrides)
    except ValueError as exc:
        raise UsageError(f"--plant-set: {exc}") from None
    return plant_overrides


def _check_run_size(
    sc,
    overrides: dict[str, float],
    allow_large: bool,
    runs: int = 1,
    at_once: int = 1,
    recorded: int = 1,
) -> None:
    """Refuse, before it starts, a command whose runs would take hours or fill the memory or
    a disk (a mistyped timestep or grid): :func:`skidsteer.run.budget.check_budget` for
    ``runs`` runs of ``sc``, ``at_once`` of them in memory together, ``recorded`` written."""
    from skidsteer.run.simulation import run_params

    try:
        rp, _ = run_params(sc, overrides)
    except (ValueError, KeyError) as exc:
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    dt = rp.simulation.timestep_s
    try:
        check_budget(
            f"{sc.name}: {sc.duration_s:g} s at timestep {dt:g} s",
            sc.duration_s / dt,
            runs=runs,
            at_once=at_once,
            recorded=recorded,
            allow_large=allow_large,
        )
    except BudgetError as exc:
        raise UsageError(str(exc)) from None


class _PROGRESS:
    """Whether a progress line is open on stderr (a message then starts a line of its own)."""

    open = False


def _progress(done: int, total: int) -> None:
    from skidsteer.studies.evaluation import print_progress

    _PROGRESS.open = done < total  # first: a signal may arrive as soon as the line is out
    print_progress(done, total)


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
            import numpy as np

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


def _number_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma list of numbers") from None
    if not values or any(not math.isfinite(v) or v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: need non-negative finite numbers")
    return values


CTL = ("baseline", "predictive")


def _controller(text: str) -> str:
    """``--controller``: a built-in, or ``module:Name`` of the controller interface (found
    and checked now, so a bad name ends before any run; the runs import it again)."""
    if text in CTL:
        return text
    from skidsteer.run.controller import ControllerError, resolve

    try:
        resolve(text)
    except ControllerError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _controller_arg(s: argparse.ArgumentParser) -> None:
    s.add_argument(
        "--controller",
        type=_controller,
        default=None,
        metavar="baseline|predictive|MODULE:NAME",
        help="velocity controller (default: the scenario's, else baseline); MODULE:NAME a "
        "controller of your own (docs/controllers.md)",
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
    from skidsteer.run.sensors import sensor_overrides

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


# -- measured logs: import, identify, observe -------------------------------------------------
def _existing(path_text: str, what: str) -> Path:
    path = Path(path_text)
    if not path.exists():
        raise UsageError(f"{what} {path_text!r} does not exist")
    if not path.is_file():
        raise UsageError(f"{what} {path_text!r} is not a regular file (a directory, a FIFO)")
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
    from skidsteer.run.simulation import run_params

    try:
        nominal = run_params(sc, overrides)[0].as_flat_dict()
    except (ValueError, KeyError) as exc:
        raise UsageError(str(exc.args[0] if isinstance(exc, KeyError) else exc)) from None
    model = _read_model(path_text).overrides()
    plant = {k: float(nominal[k]) for k in model if k.startswith("hydraulics.")}
    return {**model, **overrides}, {**plant, **plant_overrides}


def _json_ready(value: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays unwrapped, a non-finite number as null (JSON
    has no NaN; it stands where a figure is undefined, such as a swing with no samples)."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    np = sys.modules.get("numpy")  # no numpy value exists before numpy is imported
    if np is not None and isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if np is not None and isinstance(value, np.generic):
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
