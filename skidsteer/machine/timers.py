"""MuJoCo's stage timers, off where nothing reads them.

MuJoCo reads a clock twice per stage of every step to fill ``MjData.timer``; a lone machine's
step costs measurably more for it (``benchmarks/bench_speed.py``: bare steps with and without).
The clock is MuJoCo's process-global ``mjcb_time`` callback, so turning the timers off is a
matter of the whole process: :func:`stage_timers` installs a clock that reads 0 while any
caller holds it off and restores the callback found before when the last one lets go (threads
may hold it at once: a batch's parts, runs on an executor's threads).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import mujoco

_LOCK = threading.Lock()
_HOLDERS = 0
_SAVED: object = None
_ZERO_CLOCK: Any = None


def _clock_zero() -> float:
    return 0.0


def zero_clock() -> Any:
    """A C clock that always reads 0, for ``mujoco.set_mjcb_time`` (a numba ``cfunc``,
    compiled on first use and cached; compiled each process where no cache can be written)."""
    global _ZERO_CLOCK
    if _ZERO_CLOCK is None:
        from numba import cfunc, types

        try:
            _ZERO_CLOCK = cfunc(types.float64(), cache=True)(_clock_zero)
        except RuntimeError:  # no writable cache directory
            _ZERO_CLOCK = cfunc(types.float64())(_clock_zero)
    return _ZERO_CLOCK.ctypes


@contextmanager
def stage_timers(on: bool) -> Iterator[None]:
    """MuJoCo's stage timers as asked for the duration: ``on`` leaves them as they are
    (``MjData.timer`` filled), otherwise they read a clock that stays at 0."""
    global _HOLDERS, _SAVED
    if on:
        yield
        return
    with _LOCK:
        if _HOLDERS == 0:
            _SAVED = mujoco.get_mjcb_time()
            mujoco.set_mjcb_time(zero_clock())
        _HOLDERS += 1
    try:
        yield
    finally:
        with _LOCK:
            _HOLDERS -= 1
            if _HOLDERS == 0:
                mujoco.set_mjcb_time(_SAVED)
                _SAVED = None
