"""Operator commands: a joystick position in [-1, 1] over time, as piecewise-linear ramps."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JoystickProfile:
    """Joystick position u(t) through breakpoints (t_s, u), linear between, held after the last.

    u = +1 asks for full lifting speed, -1 for full lowering speed.
    """

    times_s: tuple[float, ...]
    commands: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.times_s) != len(self.commands) or not self.times_s:
            raise ValueError(
                f"joystick profile needs matching, non-empty times and commands; got "
                f"{len(self.times_s)} times and {len(self.commands)} commands"
            )
        for t in self.times_s:
            if not math.isfinite(t) or t < 0.0:
                raise ValueError(f"joystick breakpoint time {t!r} s must be finite and >= 0")
        if any(b <= a for a, b in zip(self.times_s, self.times_s[1:], strict=False)):
            raise ValueError(f"joystick breakpoint times {list(self.times_s)} must increase")
        for u in self.commands:
            if not math.isfinite(u) or abs(u) > 1.0:
                raise ValueError(f"joystick command {u!r} is outside the allowed range [-1, 1]")

    @classmethod
    def from_points(cls, points: Sequence[Sequence[float]]) -> JoystickProfile:
        try:
            times = tuple(float(p[0]) for p in points)
            cmds = tuple(float(p[1]) for p in points)
        except (TypeError, ValueError, IndexError):
            raise ValueError(
                f"joystick profile {points!r} must be a list of [t_s, command] pairs"
            ) from None
        return cls(times, cmds)

    def __call__(self, t_s: float | np.ndarray) -> np.ndarray:
        return np.interp(t_s, self.times_s, self.commands)

    def points(self) -> list[list[float]]:
        return [[t, u] for t, u in zip(self.times_s, self.commands, strict=True)]
