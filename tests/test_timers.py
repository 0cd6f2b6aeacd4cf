"""MuJoCo's stage timers: off for a run (nothing reads them), the global clock restored."""

import threading

import mujoco
import numpy as np

from skidsteer.machine.multibody import Machine
from skidsteer.machine.timers import stage_timers
from skidsteer.run.simulation import simulate


def _step_timer(on):
    mach = Machine(0.0)
    with stage_timers(on):
        mujoco.mj_step(mach.model, mach.data, nstep=20)
    return mach.data.timer[mujoco.mjtTimer.mjTIMER_STEP]


def test_timers_off_record_nothing_and_on_leaves_them():
    before = mujoco.get_mjcb_time()
    off = _step_timer(False)
    assert off.duration == 0.0 and off.number == 20  # counted, never timed
    assert mujoco.get_mjcb_time() is before
    on = _step_timer(True)
    assert on.duration > 0.0 and on.number == 20


def test_the_clock_is_restored_after_the_last_holder_on_any_thread():
    before = mujoco.get_mjcb_time()
    inside = threading.Event()
    release = threading.Event()

    def hold():
        with stage_timers(False):
            inside.set()
            release.wait(10)

    t = threading.Thread(target=hold)
    t.start()
    inside.wait(10)
    with stage_timers(False):
        off = mujoco.get_mjcb_time()
        assert off is not before
    assert mujoco.get_mjcb_time() is off  # the thread still holds them off
    release.set()
    t.join()
    assert mujoco.get_mjcb_time() is before


def test_a_run_is_the_same_with_and_without_timers():
    runs = [
        simulate("hold", payload_kg=0.0, overrides={"simulation.stage_timers": flag})
        for flag in (0.0, 1.0)
    ]
    for key, value in runs[0].boom.items():
        np.testing.assert_array_equal(runs[1].boom[key], value, err_msg=key)
    assert mujoco.get_mjcb_time() is None
