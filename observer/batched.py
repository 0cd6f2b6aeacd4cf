"""The predictive observer for many machines at once (the batch's), compiled by numba.

:class:`BatchedObserver` holds one estimate per machine and advances all of them per sample
in one compiled loop over machines. The loop calls the very kernels the streaming
:class:`~observer.predictive.PredictiveObserver` runs on Python floats
(:func:`~observer.predictive.make_observer_kernels`, compiled here: the same operations in
the same order), so each machine's estimate, load and prediction are bit-identical to its own
streaming observer's. The model pick of the scheduled observer (which design of the bank) is
compiled too (:func:`pick_design`: ``np.interp`` and ``log`` as the streaming pick computes
them).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from observer.predictive import (
    COEF_B,
    COEF_FIXED,
    PredictiveObserver,
    make_observer_kernels,
)


def _source_hash() -> str:
    """numba keys a cached function on its own code and closure only; the kernels it calls
    live in predictive.py, so the cached loops carry this hash and recompile when it changes."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ("predictive.py", "batched.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()


def _cached(fn: Any) -> Any:
    # nogil: the loops touch arrays only, so parts of a fleet on threads run them side by side
    try:
        return njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # no writable cache directory: compiled each process
        return njit(cache=False, nogil=True)(fn)


_step, _predict = make_observer_kernels(math.tanh, jit=njit(cache=False))


@njit(cache=False, nogil=True)
def pick_design(x_m, load_n, schedule, grid):
    """The scheduled observer's design for one machine: m_eq at the measured extension
    ``x_m`` and the payload the load estimate implies, the bank's nearest in log m_eq.
    ``schedule`` (6, n): extension, F_L0, dF_L/dkg, m_eq0, dm_eq/dkg over the extension, and
    the largest payload (row 5, every entry); ``grid`` the bank's log m_eq."""
    x = schedule[0]
    f0 = np.interp(x_m, x, schedule[1])
    f1 = np.interp(x_m, x, schedule[2])
    payload = min(max((load_n - f0) / f1, 0.0), schedule[5, 0])
    m_eq = np.interp(x_m, x, schedule[3]) + payload * np.interp(x_m, x, schedule[4])
    lm = math.log(m_eq)
    best, i = abs(grid[0] - lm), 0
    for j in range(1, grid.shape[0]):
        dist = abs(grid[j] - lm)
        if dist < best:
            best, i = dist, j
    return i


def _make_loops(source_hash: str) -> tuple[Any, Any]:
    # Inputs shared by all machines come as arrays of one row (u_now (1,), future (1, n - 1)):
    # row 0 is read for every machine, so nothing is broadcast per sample. Each machine's
    # coefficients are table[side, design]: the side from its measured dp (the streaming
    # observer's pick), the design from the schedule (0 unless scheduled).
    def update_many(x, integral, load, y0, y1, y2, u_now, future, table, design, side, g, out):
        """PredictiveObserver.update_floats for every machine i: x (4, N), integral and load
        (N,) updated in place; u_now (N,) or (1,); future (N, n - 1) or (1, n - 1); table
        (side, design, coefficient); design (N,); side (N,) written; out (N,) the prediction
        with that future."""
        if len(source_hash) == 0:  # never: the hash is in the closure for the cache key
            return
        shared_u = u_now.shape[0] == 1
        shared_f = future.shape[0] == 1
        for i in range(x.shape[1]):
            s = 0 if y1[i] - y2[i] >= 0.0 else 1
            side[i] = s
            kk = table[s, design[i]]
            u = u_now[0] if shared_u else u_now[i]
            n0, n1, n2, n3, integral[i], load[i] = _step(
                x[0, i], x[1, i], x[2, i], x[3, i], integral[i], y0[i], y1[i], y2[i], u, kk, g
            )
            x[0, i] = n0
            x[1, i] = n1
            x[2, i] = n2
            x[3, i] = n3
            coul = g[5] * math.tanh(n1 / g[6]) if g[7] else 0.0
            f = future[0] if shared_f else future[i]
            out[i] = _predict(n0, n1, n2, n3, f, load[i] + coul, kk)

    def baselines_many(x, load, table, design, side, g, u_now, u_prev, held_out, ramped_out):
        """The rejected futures for every machine, as the single run builds them: u_now held
        (``held_out``) and the last two inputs extrapolated (``ramped_out``)."""
        if len(source_hash) == 0:
            return
        n_future = table.shape[2] - COEF_FIXED
        held = np.empty(n_future)
        ramp = np.empty(n_future)
        shared_u = u_now.shape[0] == 1
        shared_p = u_prev.shape[0] == 1
        for i in range(x.shape[1]):
            kk = table[side[i], design[i]]
            u = u_now[0] if shared_u else u_now[i]
            up = u_prev[0] if shared_p else u_prev[i]
            step_u = u - up
            for j in range(n_future):
                held[j] = u
                ramp[j] = u + step_u * float(j + 1)
            x1 = x[1, i]
            coul = g[5] * math.tanh(x1 / g[6]) if g[7] else 0.0
            total = load[i] + coul
            held_out[i] = _predict(x[0, i], x1, x[2, i], x[3, i], held, total, kk)
            ramped_out[i] = _predict(x[0, i], x1, x[2, i], x[3, i], ramp, total, kk)

    return _cached(update_many), _cached(baselines_many)


_update_many, _baselines_many = _make_loops(_source_hash())


class BatchedObserver:
    """:class:`~observer.predictive.PredictiveObserver` for ``n_machines`` at once, all built
    like ``template`` (one design bank, one set of gains); arrays over machines in and out."""

    def __init__(self, template: PredictiveObserver, n_machines: int) -> None:
        self.t = template
        self.n_machines = n_machines
        self.n = template.n
        self.table = np.array(template._coefs)  # (side, design, coefficient)
        self.gains = tuple(float(v) for v in template._gains[:7]) + (bool(template._gains[7]),)
        self.x = np.zeros((4, n_machines))
        self.integral = np.zeros(n_machines)
        self.load = np.zeros(n_machines)
        self.side = np.zeros(n_machines, dtype=np.intp)  # of the last update
        self.design = np.zeros(n_machines, dtype=np.intp)
        self.started = False
        sch = template.schedule
        # (0, 1) and one grid point when unscheduled: the compiled loops test the row count
        self.schedule_table = np.zeros((0, 1))
        self.grid = np.zeros(1)
        if sch is not None:
            self.grid = np.array(template._bank_log_list)
            rows = (sch.extension_m, sch.load0_n, sch.load_per_kg_n, sch.m_eq0_kg, sch.m_eq_per_kg)
            self.schedule_table = np.array(
                [np.asarray(a, dtype=float) for a in rows]
                + [np.full(len(sch.extension_m), float(sch.payload_max_kg))]
            )

    def start(self, y0: np.ndarray, y1: np.ndarray, y2: np.ndarray) -> None:
        """Start every machine's estimate at the first measurement (as the streaming
        observer's ``reset``): x_hat = (V, 0, p_A, p_B), F_hat = C_d y. In place: compiled
        callers hold these arrays."""
        t = self.t
        self.x[:] = np.array([y0, np.zeros(self.n_machines), y1, y2], dtype=float)
        self.load[:] = [float(t.C_d @ np.array([a, b, c])) for a, b, c in zip(y0, y1, y2)]
        ki = t.params.load_ki_per_s
        self.integral[:] = self.load / (ki * t.T) if ki > 0 else 0.0
        self.started = True

    def _pick_design(self, x_m: np.ndarray) -> None:
        """The scheduled observer's design of every machine (the streaming pick)."""
        for i, (x, load) in enumerate(zip(np.asarray(x_m, dtype=float).tolist(), self.load)):
            self.design[i] = pick_design(x, load, self.schedule_table, self.grid)

    def _rows(self, values: Any, width: int) -> np.ndarray:
        """(N, width) per machine, or (1, width) for one set of values shared by all; width 1
        gives (N,) or (1,)."""
        if width == 0:
            return np.zeros((1, 0))
        if width == 1:
            return np.asarray(values, dtype=float).reshape(-1)
        try:
            v = np.asarray(values, dtype=float)
        except ValueError:  # floats beside per-machine arrays (a delay line filling up)
            v = np.stack(np.broadcast_arrays(*(np.asarray(u, dtype=float) for u in values)))
        return np.ascontiguousarray(v.reshape(width, -1).T)

    def update(self, y0, y1, y2, u_now, future, x_m) -> np.ndarray:
        """One sample for every machine: measurements y0..y2 and x_m (N,), the applied input
        u_now (N,) or one for all, the known future inputs (n - 1 values or arrays); returns
        the predicted dp (N,)."""
        return self.update_rows(
            y0, y1, y2, self._rows(u_now, 1), self._rows(future, self.n - 1), x_m
        )

    def update_rows(self, y0, y1, y2, u_now, future, x_m, out=None) -> np.ndarray:
        """:meth:`update` with the inputs already as rows: u_now (N,) or (1,), future
        (N, n - 1) or (1, n - 1), float arrays; the prediction goes to ``out`` if given."""
        if not self.started:
            self.start(y0, y1, y2)
        if self.t.schedule is not None:
            self._pick_design(x_m)
        out = np.empty(self.n_machines) if out is None else out
        _update_many(
            self.x,
            self.integral,
            self.load,
            y0,
            y1,
            y2,
            u_now,
            future,
            self.table,
            self.design,
            self.side,
            self.gains,
            out,
        )
        return out

    def baselines(self, u_now, u_prev) -> tuple[np.ndarray, np.ndarray]:
        """The paper's rejected futures predicted from the present estimates: (u_now held,
        u_now and u_prev extrapolated), each (N,)."""
        n = self.n_machines
        held, ramped = np.empty(n), np.empty(n)
        _baselines_many(
            self.x,
            self.load,
            self.table,
            self.design,
            self.side,
            self.gains,
            self._rows(u_now, 1),
            self._rows(u_prev, 1),
            held,
            ramped,
        )
        return held, ramped

    def shift_input(self, changed: np.ndarray, delta: np.ndarray) -> None:
        """x_hat += B[:, 0] * delta where ``changed`` (the governor's correction)."""
        k = self.table[self.side, self.design]
        for j in range(4):  # column 0 of B (4 x 2, row-major): the input V_d
            col = COEF_B + 2 * j
            self.x[j] = np.where(changed, self.x[j] + k[:, col] * delta, self.x[j])

    @property
    def dp_hat(self) -> np.ndarray:
        return self.x[2] - self.x[3]
