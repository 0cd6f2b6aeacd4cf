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

import mujoco

_LOCK = threading.Lock()
_HOLDERS = 0
_SAVED: object = None


@contextmanager
def stage_timers(on: bool) -> Iterator[None]:
    """MuJoCo's stage timers as asked for the duration: ``on`` leaves them as they are
    (``MjData.timer`` filled), otherwise they read a clock that stays at 0."""
    global _HOLDERS, _SAVED
    if on:
        yield
        return
    from hydraulics.native import zero_clock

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
