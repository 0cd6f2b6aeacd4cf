"""Setting up: ``warm-up``, which compiles every kernel before the first real command."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def cmd_warm_up(args: argparse.Namespace) -> int:
    from skidsteer.run.warm_up import warm_up

    def report(name: str, wall: float, cpu: float) -> None:
        print(f"{name:<55} {wall:6.2f} s ({cpu:.2f} s CPU)", flush=True)

    done = warm_up(None if args.quiet else report)
    if not args.quiet:
        total = sum(wall for _, wall in done)
        print(f"{'all compiled and cached':<55} {total:6.2f} s", file=sys.stdout)
    return 0


def add_parsers(sub: Any) -> None:
    """The commands' parsers, each next to its command's options."""
    s = sub.add_parser(
        "warm-up",
        help="compile and cache every compiled kernel (the circuit's callbacks, the control "
        "sample, ...), so that the first command after set-up does not pay for it",
    )
    s.add_argument("--quiet", action="store_true", help="print nothing")
    s.set_defaults(func=cmd_warm_up)
