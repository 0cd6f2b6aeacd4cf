"""Every compiled kernel a command uses, compiled (or loaded from numba's cache) in one go.

A fresh checkout compiles the circuit's MuJoCo callbacks, the control sample and the studies'
small loops on their first use, some 30 s of CPU; ``skidsteer warm-up`` (the README's set-up
command runs it) pays that once, so the first real command does not. numba caches each kernel
in the ``__pycache__`` beside its source, keyed on that source: after an edit the warm-up
compiles again what changed.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def _native_callbacks() -> None:
    import hydraulics.native  # noqa: F401  (the callbacks compile as the module loads)


def _zero_clock() -> None:
    from skidsteer.machine.timers import zero_clock

    zero_clock()


def _control_sample() -> None:
    from skidsteer.run.operator import JoystickProfile
    from skidsteer.run.scenarios import Scenario
    from skidsteer.run.simulation import simulate

    # one specialisation serves every run: a machine or a fleet, either controller
    lower = JoystickProfile.from_points([[0.0, 0.0], [0.02, -1.0]])
    scenario = Scenario("warm-up", "a short lowering", lower, duration_s=0.05, start_fraction=0.9)
    simulate(scenario, controller="predictive")


def _alarm() -> None:
    import numpy as np

    from observer.alarms import debounced_alarm

    debounced_alarm(
        np.zeros(4),
        np.zeros(4),
        margin_pa=1.0,
        arm_pa=1.0,
        release_pa=1.0,
        hold_s=0.01,
        sample_time_s=0.005,
    )


def _identification() -> None:
    from observer.identification import compile_kernel

    compile_kernel()


KERNELS: tuple[tuple[str, Callable[[], None]], ...] = (
    ("the circuit's MuJoCo callbacks (hydraulics.native)", _native_callbacks),
    ("MuJoCo's zero clock (timers off)", _zero_clock),
    ("the control sample in MuJoCo's control callback (skidsteer.run)", _control_sample),
    ("the debounced alarm (observer.alarms)", _alarm),
    ("the fit's simulation loop (observer.identification)", _identification),
)


def warm_up(report: Callable[[str, float, float], None] | None = None) -> list[tuple[str, float]]:
    """Compile or load every kernel of :data:`KERNELS`, in order; returns (kernel, wall
    seconds) and calls ``report(kernel, wall s, CPU s)`` after each."""
    out = []
    for name, build in KERNELS:
        t0, c0 = time.perf_counter(), time.process_time()
        build()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        out.append((name, wall))
        if report is not None:
            report(name, wall, cpu)
    return out
