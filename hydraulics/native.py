"""The hydraulic actuator callback compiled to machine code (numba), called by MuJoCo directly.

The Python callbacks of :mod:`hydraulics.actuator` cost a round trip through the interpreter
three times per step; the circuit step itself, in Python floats, costs three times a bare
``mj_step``. Here the same kernels (:func:`hydraulics.circuit._make_kernels`, the same source,
compiled by numba: bit-identical results) run inside a ``cfunc`` that MuJoCo calls as a C
function pointer, so ``mj_step(m, d, nstep=N)`` runs N coupled steps without Python.

MuJoCo hands a callback only ``(m, d, actuator_id)``. Each installed actuator therefore owns
two small arrays (its *slot*: addresses into its ``MjData`` and the numbers it needs), and a
process-global table maps each ``MjData`` address to a *route*, an array over the model's
actuators holding the slot of each one's hydraulic actuator (several circuits can share one
model: :mod:`skidsteer.run.batch` puts a fleet of machines in one). The compiled code reaches that
table through an external symbol resolved by ``llvmlite.binding.add_symbol``, which keeps the
compiled functions cacheable across processes (numba's cache in ``__pycache__``).
"""

from __future__ import annotations

import ctypes
import hashlib
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numba import carray, cfunc, njit, types

from hydraulics.actuator_step import MAX_PROBES, make_actuator_step
from hydraulics.circuit import (
    N_CONST,
    N_STATES,
    _make_kernels,
    _scalar_logistic,
    _scalar_softplus,
    _scalar_softplus_slope,
)
from hydraulics.pointers import (
    address,
    float64_pointer,
    global_table,
    int64_pointer,
    load,
    store,
)

MAX_DATAS = 64  # MjData with native actuators at once (each may hold many actuators)

# int64 slot
I_STATE_ID = 0  # actuator id whose dyn callback advances the circuit
I_ACT = 1  # address of act[act_adr]
I_ACT_DOT = 2  # address of act_dot[act_adr]
I_LENGTH = 3  # address of actuator_length[state id]
I_VELOCITY = 4  # address of actuator_velocity[state id]
I_TIME = 5  # address of d->time
I_LOG = 6  # address of the log buffer (0: not logging)
I_LOG_ROW = 7  # next row to write
I_LOG_ROWS = 8  # rows in the buffer
I_LOG_COLS = 9
I_N_PROBES = 10
I_FLOAT_SLOT = 11  # address of the float slot
I_PROBES = 12  # MAX_PROBES addresses of doubles to copy into each log row
I_SIZE = I_PROBES + MAX_PROBES

# float64 slot
F_CMD = 0  # V_d [m^3/rev]
F_LAST_TIME = 1  # time of the last advance (NaN: none)
F_LAST_V = 2
F_FORCE_PER_CYL = 3
F_FORCE = 4
F_DT = 5
F_RETRACTED = 6
F_N_CYL = 7  # cylinders sharing the force
F_WORST_ERROR = 8  # the largest step error so far, as a fraction of its tolerance
F_MISSED_AT = 9  # time of the first step that missed its tolerance (NaN: none)
F_CONST = 10  # the StepConstants
F_SIZE = F_CONST + N_CONST

# The table: [d address, route address, route length] per MjData. A route holds, for each
# actuator id of the model, the address of its hydraulic actuator's int slot (0: none).
_TABLE = np.zeros(3 * MAX_DATAS, dtype=np.int64)
_ROUTES: dict[int, np.ndarray] = {}  # d address -> its route (kept alive here)
_table_ptr = global_table("skidsteer_hydraulics_native_table_v2", _TABLE)


def _source_hash() -> str:
    """Hash of the hydraulics package's sources: numba keys a cached function on its own code
    and closure only, not on what it calls, so the cached callbacks carry this in their
    closure and are rebuilt when any circuit source changes."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(here.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


SOURCE_HASH = _source_hash()


def _cache_or_not(decorate: Callable[..., Any], **options: Any) -> Callable[[Any], Any]:
    """numba's decorator with ``cache=True``, or without where no cache directory can be
    written (a read-only install with no writable user cache): compiled each process then."""

    def wrap(fn: Any) -> Any:
        try:
            return decorate(cache=True, **options)(fn)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return decorate(cache=False, **options)(fn)

    return wrap


_jit = _cache_or_not(njit)  # plain functions: their own code is their whole key
_inline = njit(cache=False)  # closures over compiled functions: compiled into their callers


@_jit
def _clip(a, lo, hi):
    return lo if a < lo else (hi if a > hi else a)


@_jit
def _where(cond, a, b):
    return a if cond else b


@_jit
def _maximum(a, b):
    return b if a < b else a


_softplus = _jit(_scalar_softplus)
_logistic = _jit(_scalar_logistic)
_softplus_slope = _jit(_scalar_softplus_slope)


@_jit
def _matrix(n, m):
    return np.zeros((n, m))


@_jit
def _absolute(a):
    return abs(a)


@_jit
def _every(b):
    return b


_PRIMITIVES = (
    math.exp,
    math.sqrt,
    math.tanh,
    _softplus,
    _logistic,
    _softplus_slope,
    _clip,
    _maximum,
    _where,
    _absolute,
    _every,
    _matrix,
)


def compiled_step_kernel(forward_differences: bool = False) -> Any:
    """The circuit step over the compiled primitives (not cached: compiled into its caller);
    ``forward_differences`` builds the step linearised by the forward-difference Jacobian."""
    step = _make_kernels(*_PRIMITIVES, jit=_inline, forward_differences=forward_differences)[0]
    return _inline(step)


_step_py, _force_py, _rhs_py, _, _ = _make_kernels(*_PRIMITIVES, jit=_inline)
# Not cached themselves (their closures hold dispatchers, whose pickles differ per process);
# the cached callbacks below compile them in.
step_kernel_native = _inline(_step_py)
cylinder_force_kernel_native = _inline(_force_py)
_actuator_step = make_actuator_step(cylinder_force_kernel_native, step_kernel_native, jit=_inline)


@_jit
def _find(d_addr, actuator_id):
    """(int slot, float slot) addresses of ``actuator_id``'s hydraulic actuator, or (0, 0)."""
    table = _table_ptr()
    for j in range(MAX_DATAS):
        if table[3 * j] == d_addr:
            if actuator_id < 0 or actuator_id >= table[3 * j + 2]:
                return 0, 0
            ia = int64_pointer(table[3 * j + 1])[actuator_id]
            if ia == 0:
                return 0, 0
            return ia, int64_pointer(ia)[I_FLOAT_SLOT]
    return 0, 0


@_inline
def _advance(ia, fa, actuator_id):
    """HydraulicActuator.advance on the slot: the same actuator step (make_actuator_step),
    MuJoCo's numbers read and written through their addresses."""
    s = int64_pointer(ia)
    f = float64_pointer(fa)
    if actuator_id != s[I_STATE_ID]:
        return
    act, act_dot = s[I_ACT], s[I_ACT_DOT]
    c = carray(float64_pointer(fa + 8 * F_CONST), N_CONST)
    x = load(s[I_LENGTH]) - f[F_RETRACTED]
    v = load(s[I_VELOCITY])
    s0, s1, s2 = load(act), load(act + 8), load(act + 16)
    s3, s4, s5 = load(act + 24), load(act + 32), load(act + 40)
    s6, s7 = load(act + 48), load(act + 56)
    t = load(s[I_TIME])
    force, per_cylinder, r0, r1, r2, r3, r4, r5, r6, r7, err = _actuator_step(
        s0,
        s1,
        s2,
        s3,
        s4,
        s5,
        s6,
        s7,
        f[F_CMD],
        x,
        v,
        t,
        f[F_LAST_TIME],
        f[F_LAST_V],
        f[F_DT],
        f[F_N_CYL],
        c,
    )
    f[F_FORCE] = force
    f[F_FORCE_PER_CYL] = per_cylinder
    f[F_LAST_TIME] = t
    f[F_LAST_V] = v
    if err > f[F_WORST_ERROR]:
        f[F_WORST_ERROR] = err
        if err > 1.0 and math.isnan(f[F_MISSED_AT]):
            f[F_MISSED_AT] = t
    store(act_dot, r0)
    store(act_dot + 8, r1)
    store(act_dot + 16, r2)
    store(act_dot + 24, r3)
    store(act_dot + 32, r4)
    store(act_dot + 40, r5)
    store(act_dot + 48, r6)
    store(act_dot + 56, r7)
    log = s[I_LOG]
    row = s[I_LOG_ROW]
    if log != 0 and row < s[I_LOG_ROWS]:
        base = log + 8 * row * s[I_LOG_COLS]
        store(base, s0)
        store(base + 8, s1)
        store(base + 16, s2)
        store(base + 24, s3)
        store(base + 32, s4)
        store(base + 40, s5)
        store(base + 48, s6)
        store(base + 56, s7)
        for j in range(s[I_N_PROBES]):
            store(base + 8 * (N_STATES + j), load(s[I_PROBES + j]))
        s[I_LOG_ROW] = row + 1


_SIG = types.float64(types.voidptr, types.voidptr, types.int32)


def _make_callbacks(source_hash: str) -> tuple[Any, Any]:
    def act_dyn(m, d, actuator_id):
        if len(source_hash) == 0:  # never: the hash is in the closure for the cache key
            return -1.0
        ia, fa = _find(address(d), actuator_id)
        if ia != 0:
            _advance(ia, fa, actuator_id)
        return 0.0

    def act_bias(m, d, actuator_id):
        if len(source_hash) == 0:
            return -1.0
        ia, fa = _find(address(d), actuator_id)
        if ia == 0:
            return 0.0
        return float64_pointer(fa)[F_FORCE_PER_CYL]

    compile_cfunc = _cache_or_not(lambda **o: cfunc(_SIG, **o))
    return compile_cfunc(act_dyn), compile_cfunc(act_bias)


_act_dyn, _act_bias = _make_callbacks(SOURCE_HASH)


_TIME_OFFSET: int | None = None


def time_address(data: mujoco.MjData) -> int:
    """Address of ``d->time``: found once by writing marker values and looking for them in the
    struct (the Python binding gives no address for scalar fields). The scan reads forward in
    small blocks and stops at the first hit, so it never reads past the struct: ``time`` is
    followed by some 250 pointer fields (mjdata.h)."""
    global _TIME_OFFSET
    base = int(data._address)
    if _TIME_OFFSET is None:
        saved = data.time
        marker, check = -1.234567890123e-77, 9.87654321e-66
        block = 1024
        found = None
        try:
            data.time = marker
            for start in range(0, 1 << 20, block):
                raw = np.frombuffer(ctypes.string_at(base + start, block), dtype=np.float64)
                hits = np.flatnonzero(raw == marker)
                if hits.size:
                    found = start + 8 * int(hits[0])
                    break
            if found is not None:
                data.time = check
                if ctypes.c_double.from_address(base + found).value != check:
                    found = None
        finally:
            data.time = saved
        if found is None:
            raise RuntimeError("could not locate mjData.time for the native callback")
        _TIME_OFFSET = found
    addr = base + _TIME_OFFSET
    value, now = ctypes.c_double.from_address(addr).value, data.time
    if value != now and not (math.isnan(value) and math.isnan(now)):
        raise RuntimeError("mjData.time is not where the native callback expects it")
    return addr


def register(
    data: mujoco.MjData,
    n_actuators: int,
    actuator_ids: Sequence[int],
    int_slot: np.ndarray,
    float_slot: np.ndarray,
) -> None:
    """Route the callbacks for ``actuator_ids`` of ``data`` (a model with ``n_actuators``)
    to this slot; an actuator already routed elsewhere is taken over."""
    d_addr = int(data._address)
    # Addresses first: nothing below allocates, so no finalizer of an older actuator on this
    # MjData can run (and empty the route) between looking the route up and writing to it.
    int_addr, float_addr = int(int_slot.ctypes.data), int(float_slot.ctypes.data)
    ids = [int(a) for a in actuator_ids]
    for a in ids:
        if not 0 <= a < n_actuators:
            raise ValueError(f"actuator id {a} outside 0..{n_actuators - 1}")
    route = _ROUTES.get(d_addr)
    if route is None or route.size != n_actuators:
        free = [j for j in range(MAX_DATAS) if _TABLE[3 * j] in (0, d_addr)]
        if not free:
            raise RuntimeError(f"native hydraulic actuators on at most {MAX_DATAS} MjData at once")
        route = np.zeros(n_actuators, dtype=np.int64)
        route_addr = int(route.ctypes.data)
        j = free[0]
        _TABLE[3 * j : 3 * j + 3] = 0
        _ROUTES[d_addr] = route
        _TABLE[3 * j + 1] = route_addr
        _TABLE[3 * j + 2] = n_actuators
        _TABLE[3 * j] = d_addr
    int_slot[I_FLOAT_SLOT] = float_addr
    for a in ids:
        route[a] = int_addr


def unregister(data: mujoco.MjData, int_slot: np.ndarray | None = None) -> bool:
    """Remove ``data``'s routes (only those to ``int_slot``, when given: a later actuator on
    the same MjData keeps its own); True when no native actuator is left anywhere."""
    d_addr = int(data._address)
    route = _ROUTES.get(d_addr)
    if route is not None:
        if int_slot is None:
            route[:] = 0
        else:
            route[route == int_slot.ctypes.data] = 0
        if not route.any():
            for j in range(MAX_DATAS):
                if _TABLE[3 * j] == d_addr:
                    _TABLE[3 * j : 3 * j + 3] = 0
            del _ROUTES[d_addr]
    return not _ROUTES


def registered(data: mujoco.MjData) -> bool:
    """Whether some native actuator is installed for ``data``."""
    route = _ROUTES.get(int(data._address))
    return route is not None and bool(route.any())


def callbacks() -> tuple[object, object]:
    """The (act_dyn, act_bias) C function pointers for ``mujoco.set_mjcb_*``."""
    return _act_dyn.ctypes, _act_bias.ctypes
