"""A run that fails says so: the physics' own alarms and the results' finiteness, turned into
one :class:`RunError` naming what failed and when.

Three things can go silently wrong inside ``mj_step``: an exception in the compiled circuit
callback (numba can only print it, "Exception ignored", and the step goes on without the
circuit), a MuJoCo warning (a NaN or huge acceleration makes MuJoCo reset the state and write
``MUJOCO_LOG.TXT`` into the working directory), and numbers that overflow to inf or NaN
without either. :class:`PhysicsGuard` catches the first two while a run steps (MuJoCo's
warnings go to it instead of the log file); :func:`check_finite` the third, on the results.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np


class RunError(ValueError):
    """A run whose physics failed or whose results are not finite: nothing of it is written."""


_lock = threading.Lock()
_users = 0
_saved: tuple[Any, Any] | None = None
_failures: dict[int, list[str]] = {}  # thread -> what went wrong in its mj_step calls


def _record(text: str) -> None:
    with _lock:
        _failures.setdefault(threading.get_ident(), []).append(text)


def _on_unraisable(hook: Any) -> None:
    exc = hook.exc_value
    _record(f"the circuit callback raised {type(exc).__name__}: {exc}")


def _on_mujoco_warning(message: str) -> None:
    _record(f"MuJoCo: {message.strip()}")


class PhysicsGuard:
    """While entered, exceptions in callbacks and MuJoCo's warnings are collected per thread
    (process-wide hooks, installed by the first guard and restored by the last);
    :meth:`check` raises the first as a :class:`RunError`."""

    def __init__(self, what: str, timestep_s: float) -> None:
        self.what = what
        self.timestep_s = timestep_s

    def __enter__(self) -> PhysicsGuard:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Begin collecting (what ``with`` does on entry)."""
        global _users, _saved
        with _lock:
            if _users == 0:
                _saved = (sys.unraisablehook, mujoco.get_mju_user_warning())
                sys.unraisablehook = _on_unraisable
                mujoco.set_mju_user_warning(_on_mujoco_warning)
            _users += 1
            _failures.pop(threading.get_ident(), None)

    def stop(self) -> None:
        """Stop collecting; the last guard restores the hooks it found."""
        global _users, _saved
        with _lock:
            _failures.pop(threading.get_ident(), None)
            _users -= 1
            if _users == 0 and _saved is not None:
                sys.unraisablehook, previous = _saved
                mujoco.set_mju_user_warning(previous)
                _saved = None

    def check(self, t_s: float) -> None:
        """Raise if anything went wrong in this thread's steps up to ``t_s``."""
        got = _failures.get(threading.get_ident())
        if got:
            raise RunError(
                f"{self.what}: the physics failed by t = {t_s:.4g} s ({got[0]}); these "
                f"parameters are not resolved at simulation.timestep_s={self.timestep_s:g}: "
                "a smaller step, or a parameter within its physical range"
            )


def check_step_tolerance(
    what: str,
    payloads: Sequence[float],
    actuators: Sequence[Any],
    tolerance: Any,
    timestep_s: float,
) -> None:
    """Raise a :class:`RunError` if a machine's circuit step missed its tolerance even in its
    finest sub-steps (hydraulics.step_error): its results would depend on the step."""
    for payload, act in zip(payloads, actuators):
        t = act.tolerance_missed_at_s
        if t == t:  # not NaN
            raise RunError(
                f"{what} at {payload:g} kg: the circuit step missed its tolerance at t = "
                f"{t:.4g} s even in its finest sub-steps (hydraulics.step.pressure_tolerance_pa="
                f"{tolerance.pressure_tolerance_pa:g}, lift_tolerance="
                f"{tolerance.lift_tolerance:g}); nothing written: a smaller "
                f"simulation.timestep_s than {timestep_s:g}, or a parameter within its "
                "physical range"
            )


def check_finite(what: str, channels: Mapping[str, Mapping[str, np.ndarray]]) -> None:
    """Raise a :class:`RunError` naming the first signal (in table order) that holds a NaN or
    an infinity, and the time of its first such sample (``t_s`` of its channel)."""
    for channel, signals in channels.items():
        t = np.asarray(signals["t_s"])
        for name, values in signals.items():
            v = np.asarray(values)
            if v.dtype.kind != "f":
                continue
            bad = ~np.isfinite(v)
            if bad.any():
                k = int(np.argmax(bad))
                raise RunError(
                    f"{what}: {channel} signal {name} is {v[k]} at t = {float(t[k]):.4g} s "
                    f"({int(bad.sum())} of {v.size} samples not finite); nothing written"
                )
