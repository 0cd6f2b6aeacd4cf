"""The predictive observer of many machines at once: their estimates as arrays, for the
run loop's compiled control sample (:mod:`skidsteer.run.control_sample`).

:class:`BatchedObserver` holds one estimate per machine (x_hat, the load estimator's
integral, F_hat, the last side and design) and the constants every machine shares: the
coefficient table of each bank and design, the gains, the kinematic schedule. The compiled
sample advances all machines with the kernels the streaming
:class:`~observer.predictive.PredictiveObserver` runs on Python floats
(:func:`~observer.predictive.make_observer_kernels`), so each machine's estimate, load and
prediction are bit-identical to its own streaming observer's. The model pick of the
scheduled observer is compiled here (:func:`pick_design`, the streaming pick's functions).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from observer.predictive import PredictiveObserver, make_schedule_kernels

_interp, _m_eq, _nearest = make_schedule_kernels(njit(cache=False))


@njit(cache=False, nogil=True)
def pick_design(x_m, load_n, schedule, grid):
    """The scheduled observer's design for one machine (``PredictiveObserver._pick``'s
    functions): m_eq at the measured extension ``x_m`` and the payload the load estimate
    implies, the bank's nearest in log m_eq. ``schedule`` (6, n): extension, F_L0, dF_L/dkg,
    m_eq0, dm_eq/dkg over the extension, and the largest payload (row 5, every entry);
    ``grid`` the bank's log m_eq."""
    x = schedule[0]
    j = np.searchsorted(x, x_m, side="right") - 1  # bisect_right's, NaN past the end too
    m_eq = _m_eq(
        x_m, load_n, j, x, schedule[1], schedule[2], schedule[3], schedule[4], schedule[5, 0]
    )
    return _nearest(grid, math.log(m_eq))


class BatchedObserver:
    """:class:`~observer.predictive.PredictiveObserver` for ``n_machines`` at once, all built
    like ``template`` (one design bank, one set of gains): the state and constants the
    compiled control sample reads and advances (it holds these arrays: they change in place).
    """

    def __init__(self, template: PredictiveObserver, n_machines: int) -> None:
        self.t = template
        self.n_machines = n_machines
        self.n = template.n
        self.table = np.array(template._coefs)  # (side, design, coefficient)
        self.gains = np.array(template._gains, dtype=float)  # observer_gains; Coulomb 0/1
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
        t = self.t  # its reset, machine by machine (once a run)
        for i, y in enumerate(np.column_stack([y0, y1, y2]).astype(float)):
            t.reset(y)
            self.x[:, i] = t.x_hat
            self.load[i] = t.load_hat_n
            self.integral[i] = t._integral
        self.started = True
