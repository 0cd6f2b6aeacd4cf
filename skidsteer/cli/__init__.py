"""The ``skidsteer`` command line.

Every bad argument ends with exit status 2 and one line on stderr naming the value and what is
allowed; no traceback. One module a command group, each declaring its commands' parsers next to
the commands: :mod:`~skidsteer.cli.machine` (the machine and the model),
:mod:`~skidsteer.cli.runs` (runs and recordings), :mod:`~skidsteer.cli.studies` (studies over
many runs), :mod:`~skidsteer.cli.logs` (measured logs), :mod:`~skidsteer.cli.setup` (the
set-up's ``warm-up``); :mod:`~skidsteer.cli.common` holds the
argument types and output checks they share.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from typing import Any

from skidsteer.cli import logs, machine, runs, setup, studies
from skidsteer.cli.common import _PROGRESS, UsageError, _one_line, _Parser


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="skidsteer", description=__doc__.splitlines()[0])
    from skidsteer import __version__

    p.add_argument("--version", action="version", version=f"skidsteer {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for group in (machine, runs, studies, logs, setup):
        group.add_parsers(sub)
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that it ends like Ctrl-C: every writer removes
    its partial file on the way out."""


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated


def _one_line_warning(
    message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any
) -> None:
    """A Python warning (ours, scipy's, numpy's) as one line, without the source line."""
    print(_one_line(f"skidsteer: warning: {message}"), file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    # SIGTERM as Ctrl-C (signals can only be set from the main thread)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    shown = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except Terminated:
        print(("\n" if _PROGRESS.open else "") + "skidsteer: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except UsageError as exc:
        print(_one_line(f"skidsteer: error: {exc}"), file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except ValueError as exc:  # a controller of the interface that failed in a study's runs
        interface = sys.modules.get("skidsteer.run.controller")
        if interface is None or not isinstance(exc, interface.ControllerError):
            raise
        print(_one_line(f"skidsteer: error: {exc}"), file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the writers remove their .partial files on the way out
        # on a line of its own, also when a progress line was being drawn
        print(("\n" if _PROGRESS.open else "") + "skidsteer: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a file system that refuses: one line, exit 2
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(_one_line(f"skidsteer: error: {exc.strerror or exc}{where}"), file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = shown
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def entry() -> int:
    """The ``skidsteer`` program: :func:`main`, then the heap frozen, so that the interpreter's
    exit skips a full collection over MuJoCo's and numba's objects (0.35-0.4 s of a run's
    wall time, measured). The program never renders with MuJoCo (Rerun and matplotlib draw),
    so unless ``MUJOCO_GL`` says otherwise MuJoCo's import skips its OpenGL context (glfw:
    0.13 s of every command)."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(entry())
