"""The run inside MuJoCo: the control sample, the /tf samples, the command's transport delay and
the end-stop watch as MuJoCo's control callback, so that one ``mj_step(m, d, nstep)`` call runs
any stretch of a run without Python.

MuJoCo calls ``mjcb_control`` once per step (the model integrates ``implicitfast``: one forward
pass a step), after the step's positions and velocities and before its actuators. At step k
(t_k = k dt) :func:`step_events` does what the loop once did in Python before that step:

- every ``ctl_every`` steps the control sample of every machine
  (:mod:`skidsteer.run.control_sample`), reading the cylinder length of the step before, as a
  sample between two ``mj_step`` calls reads it (MuJoCo has already computed t_k's when the
  callback runs, so the callback keeps the last step's lengths);
- every ``tf_every`` steps the /tf poses, which MuJoCo has just computed for t_k;
- the command of the sample ``n_transport`` steps back handed to the actuators (the D/A delay);
- whether a limit constraint is active (an end stop: ``d->nefc``).

The callback is one numba ``cfunc`` for every MjData of the process: like the circuit's
(:mod:`hydraulics.native`) it finds its MjData's *route* (the addresses and shapes of the run's
arrays) in a process-global table, so fleets on threads each step their own. With
``simulation.native=0`` a Python function is the callback and calls the same compiled
:func:`step_events` with the arrays themselves (and hands the commands to the Python
actuators), so both backends run one loop. A controller of the interface (Python, called between
``mj_step`` calls) leaves the sample to the loop: the callback then does the rest.

``mjcb_control`` is one for the whole process: while a run steps, a control callback someone
else installed is set aside and put back when the last run ends. Meanwhile an MjData this
module does not step gets no control callback from the compiled one; the Python one hands it
to the callback set aside.
"""

from __future__ import annotations

import ctypes
import hashlib
import threading
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numba import carray, cfunc, njit, types

from hydraulics.native import time_address
from hydraulics.pointers import (
    address,
    float64_pointer,
    global_table,
    int64_pointer,
    load_int32,
)
from skidsteer.run import control_sample
from skidsteer.run.control_sample import _APPLIED, _control_sample

# The clock row (int64) of a route: the loop's constants and the callback's own state.
C_N_STEPS = 0
C_CTL_EVERY = 1  # steps per control sample
C_TF_EVERY = 2  # steps per /tf sample
C_N_TRANSPORT = 3  # the command's D/A delay in steps
C_SAMPLE = 4  # 1: the callback runs the control sample; 0: the loop does (a Python controller)
C_HAND_ON = 5  # 1: the callback hands each command on (a delay, or Python actuators)
C_HAND_COL = 6  # the column of ``hand_on`` the commands go to
C_NEXT_STEP = 7  # the step the next call is (its count of calls)
C_AT_STOP = 8  # 1 once a limit constraint was active at a step
C_SIZE = 9

# The float row: the step and the cylinders' retracted length.
F_DT = 0
F_RETRACTED = 1
F_SIZE = 2


def _source_hash() -> str:
    """The cached callback compiles the control sample in: it carries the sample's sources'
    hash and its own, and recompiles when one changes (numba keys on its own code only)."""
    h = hashlib.sha256(control_sample._source_hash().encode())
    h.update(Path(__file__).read_bytes())
    h.update((Path(__file__).resolve().parents[2] / "hydraulics" / "pointers.py").read_bytes())
    return h.hexdigest()


def _make_step_events(source_hash: str) -> Any:
    # Only the hash in the closure: a dispatcher there would change the cache key each process.
    def step_events(
        clock,
        floats,
        nefc,
        length_now,
        xpos,
        xquat,
        tf_body,
        tf_t,
        tf_pos,
        tf_quat,
        hand_on,
        act,
        act_index,
        length,
        lift,
        draws,
        sensor_c,
        predictive,
        joy,
        plan_now,
        plan_future,
        ref,
        hist,
        ctl,
        ctl_c,
        x,
        integral,
        load,
        side,
        design,
        table,
        gains,
        schedule,
        grid,
        u_prev,
        cmd,
        cmd_col,
        ob,
        rows,
        io,
    ):
        """The events of the step ``clock[C_NEXT_STEP]`` (the module docstring), then the
        count moved on; ``length`` (the sample's cylinder lengths) takes ``length_now``'s for
        the next step. Steps past the run's end do nothing."""
        if len(source_hash) == 0:  # never: the hash is in the closure for the cache key
            return
        k = clock[C_NEXT_STEP]
        if k >= clock[C_N_STEPS]:
            return
        dt = floats[F_DT]
        ctl_every = clock[C_CTL_EVERY]
        if clock[C_SAMPLE] != 0 and k % ctl_every == 0:
            _control_sample(
                k // ctl_every,
                k * dt,
                act,
                act_index,
                length,
                lift,
                floats[F_RETRACTED],
                draws,
                sensor_c,
                predictive,
                joy,
                plan_now,
                plan_future,
                ref,
                hist,
                ctl,
                ctl_c,
                x,
                integral,
                load,
                side,
                design,
                table,
                gains,
                schedule,
                grid,
                u_prev,
                cmd,
                cmd_col,
                ob,
                rows,
                io,
                np.int64(0),  # phase 0, typed as a Python caller's int: one specialisation
            )
        for j in range(length.shape[0]):
            length[j] = length_now[j]
        tf_every = clock[C_TF_EVERY]
        if k % tf_every == 0:
            i = k // tf_every
            tf_t[i] = k * dt
            for m in range(tf_body.shape[0]):
                for b in range(tf_body.shape[1]):
                    body = tf_body[m, b]
                    for c in range(3):
                        tf_pos[i, m, b, c] = xpos[body, c]
                    for c in range(4):
                        tf_quat[i, m, b, c] = xquat[body, c]
        j = k - clock[C_N_TRANSPORT]
        if clock[C_HAND_ON] != 0 and j >= 0 and j % ctl_every == 0:
            row, col = rows[_APPLIED], clock[C_HAND_COL]
            for m in range(hand_on.shape[0]):
                hand_on[m, col] = ob[row, j // ctl_every, m]
        if nefc > 0:
            clock[C_AT_STOP] = 1
        clock[C_NEXT_STEP] = k + 1

    return step_events


def _compiled(fn: Any, **options: Any) -> Any:
    try:
        return njit(cache=True, **options)(fn)
    except RuntimeError:  # no writable cache directory: compiled each process
        return njit(cache=False, **options)(fn)


SOURCE_HASH = _source_hash()
step_events = _compiled(_make_step_events(SOURCE_HASH), nogil=True)

#: The kinds of the route's arrays, in :func:`step_events`'s order after ``nefc`` (a float or
#: int array of that many dimensions); ``predictive`` and ``cmd_col`` are the header's.
ARRAY_KINDS = (
    ("clock", "i1"),
    ("floats", "f1"),
    ("length_now", "f1"),
    ("xpos", "f2"),
    ("xquat", "f2"),
    ("tf_body", "i2"),
    ("tf_t", "f1"),
    ("tf_pos", "f4"),
    ("tf_quat", "f4"),
    ("hand_on", "f2"),
    ("act", "f1"),
    ("act_index", "i2"),
    ("length", "f1"),
    ("lift", "i1"),
    ("draws", "f3"),
    ("sensor_c", "f1"),
    ("joy", "f2"),
    ("plan_now", "f2"),
    ("plan_future", "f3"),
    ("ref", "f2"),
    ("hist", "f2"),
    ("ctl", "f2"),
    ("ctl_c", "f1"),
    ("x", "f2"),
    ("integral", "f1"),
    ("load", "f1"),
    ("side", "i1"),
    ("design", "i1"),
    ("table", "f3"),
    ("gains", "f1"),
    ("schedule", "f2"),
    ("grid", "f1"),
    ("u_prev", "f1"),
    ("cmd", "f2"),
    ("ob", "f3"),
    ("rows", "i1"),
    ("io", "f2"),
)
H_NEFC = 0  # the route's header: the address of d->nefc,
H_PREDICTIVE = 1  # the sample's controller (1: predictive),
H_CMD_COL = 2  # and the column of ``cmd`` its commands go to
H_SIZE = 3
D_WIDTH = 5  # each array: its address and up to four extents

MAX_DATAS = 64  # MjData stepping with this callback at once
# The table: [d address, route address] per MjData.
_TABLE = np.zeros(2 * MAX_DATAS, dtype=np.int64)
_table_ptr = global_table("skidsteer_run_control_table_v1", _TABLE)


@njit(cache=False)
def _f1(r, j):
    o = H_SIZE + D_WIDTH * j
    return carray(float64_pointer(r[o]), (r[o + 1],))


@njit(cache=False)
def _f2(r, j):
    o = H_SIZE + D_WIDTH * j
    return carray(float64_pointer(r[o]), (r[o + 1], r[o + 2]))


@njit(cache=False)
def _f3(r, j):
    o = H_SIZE + D_WIDTH * j
    return carray(float64_pointer(r[o]), (r[o + 1], r[o + 2], r[o + 3]))


@njit(cache=False)
def _f4(r, j):
    o = H_SIZE + D_WIDTH * j
    return carray(float64_pointer(r[o]), (r[o + 1], r[o + 2], r[o + 3], r[o + 4]))


@njit(cache=False)
def _i1(r, j):
    o = H_SIZE + D_WIDTH * j
    return carray(int64_pointer(r[o]), (r[o + 1],))


@njit(cache=False)
def _i2(r, j):
    o = H_SIZE + D_WIDTH * j
    return carray(int64_pointer(r[o]), (r[o + 1], r[o + 2]))


def _make_callback(source_hash: str) -> Any:
    def control(m, d):
        if len(source_hash) == 0:  # never: the hash is in the closure for the cache key
            return
        table = _table_ptr()
        d_addr = address(d)
        r_addr = 0
        for j in range(MAX_DATAS):
            if table[2 * j] == d_addr:
                r_addr = table[2 * j + 1]
                break
        if r_addr == 0:  # an MjData this callback does not step
            return
        r = int64_pointer(r_addr)
        step_events(
            _i1(r, 0),
            _f1(r, 1),
            load_int32(r[H_NEFC]),
            _f1(r, 2),
            _f2(r, 3),
            _f2(r, 4),
            _i2(r, 5),
            _f1(r, 6),
            _f4(r, 7),
            _f4(r, 8),
            _f2(r, 9),
            _f1(r, 10),
            _i2(r, 11),
            _f1(r, 12),
            _i1(r, 13),
            _f3(r, 14),
            _f1(r, 15),
            r[H_PREDICTIVE] != 0,
            _f2(r, 16),
            _f2(r, 17),
            _f3(r, 18),
            _f2(r, 19),
            _f2(r, 20),
            _f2(r, 21),
            _f1(r, 22),
            _f2(r, 23),
            _f1(r, 24),
            _f1(r, 25),
            _i1(r, 26),
            _i1(r, 27),
            _f3(r, 28),
            _f1(r, 29),
            _f2(r, 30),
            _f1(r, 31),
            _f1(r, 32),
            _f2(r, 33),
            r[H_CMD_COL],
            _f3(r, 34),
            _i1(r, 35),
            _f2(r, 36),
        )

    signature = types.void(types.voidptr, types.voidptr)
    try:
        return cfunc(signature, cache=True)(control)
    except RuntimeError:  # no writable cache directory
        return cfunc(signature)(control)


_callback: Any = None
_compile_lock = threading.Lock()


def compiled_callback() -> Any:
    """The ``mjcb_control`` C function (compiled on first use, cached by numba)."""
    global _callback
    with _compile_lock:  # fleets on threads start together: one callback for all
        if _callback is None:
            _callback = _make_callback(SOURCE_HASH)
    return _callback


_NEFC_OFFSET: int | None = None


def nefc_address(data: mujoco.MjData) -> int:
    """Address of ``d->nefc`` (an int among the counters just before ``d->time``, mjdata.h),
    found once by writing marker values and looking for them in that window."""
    global _NEFC_OFFSET
    base = int(data._address)
    if _NEFC_OFFSET is None:
        window = 512
        start = time_address(data) - base - window
        saved = data.nefc
        found = None
        try:
            data.nefc = 0x5A3C5A3C
            raw = np.frombuffer(ctypes.string_at(base + start, window), dtype=np.int32)
            hits = np.flatnonzero(raw == 0x5A3C5A3C)
            if hits.size == 1:
                found = start + 4 * int(hits[0])
                data.nefc = 0x3C5A3C5A
                if ctypes.c_int.from_address(base + found).value != 0x3C5A3C5A:
                    found = None
        finally:
            data.nefc = saved
        if found is None:
            raise RuntimeError("could not locate mjData.nefc for the control callback")
        _NEFC_OFFSET = found
    return base + _NEFC_OFFSET


class Route:
    """One MjData's run as the control callback sees it: the arrays of :data:`ARRAY_KINDS`
    (held here, so their addresses stay valid), the header, and the int64 route the compiled
    callback reads."""

    def __init__(
        self,
        data: mujoco.MjData,
        arrays: dict[str, np.ndarray],
        predictive: bool,
        cmd_col: int,
    ) -> None:
        self.data = data
        self.arrays = arrays
        self.predictive = bool(predictive)
        self.cmd_col = int(cmd_col)
        route = np.zeros(H_SIZE + D_WIDTH * len(ARRAY_KINDS), dtype=np.int64)
        route[H_PREDICTIVE] = int(self.predictive)
        route[H_CMD_COL] = self.cmd_col
        for j, (name, kind) in enumerate(ARRAY_KINDS):
            a = arrays[name]
            dtype = np.float64 if kind[0] == "f" else np.int64
            if a.dtype != dtype or a.ndim != int(kind[1]) or not a.flags.c_contiguous:
                raise TypeError(
                    f"the control callback's {name}: {a.dtype} {a.ndim}-d "
                    f"{'C' if a.flags.c_contiguous else 'strided'}, expected a C-contiguous "
                    f"{kind[1]}-d {np.dtype(dtype)} array"
                )
            if not a.flags.writeable:
                raise TypeError(f"the control callback's {name} is read-only")
            o = H_SIZE + D_WIDTH * j
            route[o] = a.ctypes.data
            route[o + 1 : o + 1 + a.ndim] = a.shape
        self.route = route
        self.clock = arrays["clock"]
        #: what hands the commands to Python actuators after each step's events (install)
        self.hand_on: Any = None

    def arguments(self, nefc: int) -> tuple[Any, ...]:
        """:func:`step_events`'s arguments (a Python callback's call)."""
        a = self.arrays
        head = [a[name] for name, _ in ARRAY_KINDS]
        return (
            *head[:2],
            nefc,
            *head[2:16],
            self.predictive,
            *head[16:34],
            self.cmd_col,
            *head[34:],
        )


_lock = threading.Lock()
_routes: dict[int, Route] = {}  # d address -> its route (kept alive here)
_holders = 0
_native: bool | None = None  # the installed callback's backend (None: none installed)
_saved: Any = None


def _python_callback(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """The callback with ``simulation.native=0``: the same compiled events, and the commands
    handed to the Python actuators."""
    route = _routes.get(int(d._address))
    if route is None:
        if callable(_saved) and not isinstance(_saved, ctypes._CFuncPtr):
            _saved(m, d)  # someone else's MjData: their (Python) callback
        return
    step_events(*route.arguments(d.nefc))
    if route.hand_on is not None:
        route.hand_on()


def install(route: Route, native: bool, hand_on: Any = None) -> None:
    """Step ``route.data`` with the control callback (native: the compiled one; else the
    Python one, ``hand_on()`` after each step's events). The first install sets MuJoCo's
    process-global ``mjcb_control``; :func:`uninstall` of the last restores what was there."""
    global _holders, _native, _saved
    d_addr = int(route.data._address)
    route.hand_on = hand_on
    if native:
        route.route[H_NEFC] = nefc_address(route.data)
        callback = compiled_callback().ctypes
    else:
        callback = _python_callback
    with _lock:
        if d_addr in _routes:
            raise RuntimeError("this MjData already steps with a control callback")
        if _holders and _native != native:
            raise RuntimeError("compiled and Python control callbacks cannot step at once")
        if native:
            free = [j for j in range(MAX_DATAS) if _TABLE[2 * j] == 0]
            if not free:
                raise RuntimeError(f"the control callback steps at most {MAX_DATAS} MjData")
            j = free[0]
            _TABLE[2 * j + 1] = route.route.ctypes.data
            _TABLE[2 * j] = d_addr
        _routes[d_addr] = route
        if _holders == 0:
            _saved = mujoco.get_mjcb_control()
            mujoco.set_mjcb_control(callback)
            _native = native
        _holders += 1


def uninstall(route: Route) -> None:
    """Stop stepping ``route.data`` with the callback."""
    global _holders, _native, _saved
    d_addr = int(route.data._address)
    with _lock:
        if _routes.get(d_addr) is not route:  # not installed (or another run's)
            return
        del _routes[d_addr]
        for j in range(MAX_DATAS):
            if _TABLE[2 * j] == d_addr:
                _TABLE[2 * j : 2 * j + 2] = 0
        _holders -= 1
        if _holders == 0:
            mujoco.set_mjcb_control(_saved)
            _saved = _native = None
