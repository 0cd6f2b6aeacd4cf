"""The 5 ms control sample of every machine in one compiled call.

Per machine, in order: the sensors read the circuit and the cylinder
(:func:`~skidsteer.run.sensors.sensor_reading`); the controller plans the command for now and for
the known future (the baseline's plan comes precomputed, :meth:`BaselineVelocityController.
planned_rows`; the predictive one plans here, :func:`~skidsteer.run.control.predictive_plan`);
the observer picks its model and advances (Eq. 19-23, the kernels of
:func:`~observer.predictive.make_observer_kernels`) and predicts dp(k+n) of the plan
(Eq. 20); the predictive controller governs the command on that prediction
(:func:`~skidsteer.run.control.predictive_govern`) and the observer is told what is applied; the
rejected futures (held and ramped input) are predicted for the score. Every function is the
one the single-machine Python objects run, compiled by numba here: the same operations in the
same order, so the same bits.

:class:`ControlSample` holds the per-machine state and the run's recorded observer rows, and
one :meth:`ControlSample.run` call does all machines: no Python per machine.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from hydraulics.circuit import DISP, P_A, P_B
from observer.batched import BatchedObserver, pick_design
from observer.predictive import input_correction, make_observer_kernels, rejected_futures
from skidsteer import signals
from skidsteer.run.control import (
    PC_SCALE,
    PC_STATE,
    PC_X_M,
    BaselineVelocityController,
    PredictiveVelocityController,
    predictive_govern,
    predictive_plan,
)
from skidsteer.run.sensors import SensorArray, sensor_reading

#: The observer-channel columns the sample writes, in the order of its ``rows`` argument.
SAMPLE_COLUMNS = (
    "t_s",
    "dp_pred_pa",
    "dp_pred_held_input_pa",
    "dp_pred_ramped_input_pa",
    "dp_hat_pa",
    "load_force_hat_n",
    "disp_meas_m3",
    "p_a_meas_pa",
    "p_b_meas_pa",
    "dp_meas_pa",
    "x_meas_m",
    "disp_applied_m3",
)
(
    _T,
    _PRED,
    _HELD,
    _RAMPED,
    _DP_HAT,
    _LOAD,
    _DISP,
    _P_A,
    _P_B,
    _DP,
    _X,
    _APPLIED,
) = range(len(SAMPLE_COLUMNS))


def _source_hash() -> str:
    """numba keys a cached function on its own code only; the functions it compiles live in
    these files, so the cached sample carries their hash and recompiles when one changes."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for name in (
        "skidsteer/run/control_sample.py",
        "skidsteer/run/control.py",
        "skidsteer/run/sensors.py",
        "observer/predictive.py",
        "observer/batched.py",
        "hydraulics/circuit.py",  # the state indices it reads
    ):
        h.update((root / name).read_bytes())
    return h.hexdigest()


_step, _predict, _seal_load = make_observer_kernels(math.tanh, jit=njit(cache=False))
_reading = njit(cache=False)(sensor_reading)
_plan = njit(cache=False)(predictive_plan)
_govern = njit(cache=False)(predictive_govern)
_pick = pick_design
_correct = njit(cache=False)(input_correction)
_rejected = njit(cache=False)(rejected_futures)


@njit(cache=False)
def _sense(m, i, act, act_index, length, lift, retracted, draws, sensor_c):
    """Machine ``m``'s reading at sample ``i``: V, p_A, p_B and the position, with its noise
    draws where the sensors are noisy (``sensor_c[0]``)."""
    n0 = n1 = n2 = n3 = 0.0
    if sensor_c[0] != 0.0:
        n0, n1, n2, n3 = draws[m, i, 0], draws[m, i, 1], draws[m, i, 2], draws[m, i, 3]
    return _reading(
        act[act_index[DISP, m]],
        act[act_index[P_A, m]],
        act[act_index[P_B, m]],
        length[lift[m]] - retracted,
        n0,
        n1,
        n2,
        n3,
        sensor_c,
    )


@njit(cache=False)
def _plan_sample(
    m,
    i,
    predictive,
    joy,
    plan_now,
    plan_future,
    ref,
    hist,
    ctl,
    ctl_c,
    load,
    y2,
    queued,
    base,
    seq,
    planned_all,
    future,
):
    """Machine ``m``'s planned command at sample ``i``, and in ``future`` the known future the
    observer is told: the predictive controller plans here (its reference delay line in
    ``ref``), the baseline's plan comes precomputed."""
    n_future = plan_future.shape[2]
    n_ref = ref.shape[1]
    d = hist.shape[1]
    if predictive:
        u_read = joy[0 if joy.shape[0] == 1 else m, i]
        if n_ref:  # the reference delay line, all machines in step
            pos = i % n_ref
            u_delayed = ref[m, pos]
            ref[m, pos] = u_read
            for j in range(n_ref):
                queued[j] = ref[m, (pos + 1 + j) % n_ref]
        else:
            u_delayed = u_read
        _plan(
            u_delayed,
            queued,
            load[m],
            y2,
            ctl[m],
            hist[m],
            i % d if d else 0,
            ctl_c,
            base,
            seq,
            planned_all,
        )
        planned = planned_all[0]
        for j in range(n_future):  # the queued plan, its last value held beyond it
            if j < n_ref:
                future[j] = planned_all[1 + j]
            elif n_ref:
                future[j] = planned_all[n_ref]
            else:
                future[j] = planned
    else:
        col = 0 if plan_now.shape[1] == 1 else m
        planned = plan_now[i, col]
        for j in range(n_future):
            future[j] = plan_future[i, col, j]
    return planned


@njit(cache=False)
def _record(ob, rows, i, m, t_s, pred, dp_hat, load, y0, y1, y2, y_x, applied):
    """The recorded observer columns of machine ``m`` at sample ``i``."""
    ob[rows[_T], i, m] = t_s
    ob[rows[_PRED], i, m] = pred
    ob[rows[_DP_HAT], i, m] = dp_hat
    ob[rows[_LOAD], i, m] = load
    ob[rows[_DISP], i, m] = y0
    ob[rows[_P_A], i, m] = y1
    ob[rows[_P_B], i, m] = y2
    ob[rows[_DP], i, m] = y1 - y2
    ob[rows[_X], i, m] = y_x
    ob[rows[_APPLIED], i, m] = applied


#: The columns of the ``io`` rows (N, len) the split sample hands a controller of the
#: interface (:mod:`skidsteer.run.controller`), and takes back its command from.
IO_COLUMNS = (
    "t_s",
    "disp_meas_m3",
    "p_a_meas_pa",
    "p_b_meas_pa",
    "x_meas_m",
    "joystick",
    "joystick_delayed",
    "feedforward_m3",
    "dp_hat_pa",
    "load_force_hat_n",
    "dp_pred_pa",
)
_IO_T, _IO_V, _IO_PA, _IO_PB, _IO_X, _IO_J, _IO_JD, _IO_FF, _IO_DPH, _IO_LOAD, _IO_PRED = range(
    len(IO_COLUMNS)
)


@njit(cache=False)
def _front(
    m,
    i,
    act,
    act_index,
    length,
    lift,
    retracted,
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
    scratch,
):
    """Machine ``m``'s sample up to the command: the reading, the plan, the observer's step
    (its state left in ``x[:, m]``) and its prediction of the plan. Returns the plan and the
    prediction, and the reading."""
    queued, base, seq, planned_all, future = scratch
    y0, y1, y2, y_x = _sense(m, i, act, act_index, length, lift, retracted, draws, sensor_c)
    if predictive:  # the plan's end cushion reads the measured position
        ctl[m, PC_X_M] = y_x
    # -- the plan: now, and the known future the observer is told
    planned = _plan_sample(
        m,
        i,
        predictive,
        joy,
        plan_now,
        plan_future,
        ref,
        hist,
        ctl,
        ctl_c,
        load,
        y2,
        queued,
        base,
        seq,
        planned_all,
        future,
    )
    # -- the observer: its model, one step, the prediction of the plan
    if schedule.shape[0]:
        design[m] = _pick(y_x, load[m], schedule, grid)
    s = 0 if y1 - y2 >= 0.0 else 1
    side[m] = s
    kk = table[s, design[m]]
    x[0, m], x[1, m], x[2, m], x[3, m], integral[m], load[m] = _step(
        x[0, m],
        x[1, m],
        x[2, m],
        x[3, m],
        integral[m],
        y0,
        y1,
        y2,
        planned,
        kk,
        gains,
        y_x,
    )
    pred = _predict(
        x[0, m], x[1, m], x[2, m], x[3, m], future, _seal_load(x[1, m], load[m], gains), kk
    )
    return planned, pred, y0, y1, y2, y_x


@njit(cache=False)
def _back(
    m,
    i,
    t_s,
    planned,
    applied,
    pred,
    y0,
    y1,
    y2,
    y_x,
    x,
    load,
    side,
    design,
    table,
    gains,
    u_prev,
    cmd,
    cmd_col,
    ob,
    rows,
    held,
    ramp,
):
    """Machine ``m``'s sample from the command ``applied`` on: the observer told what is
    applied (Eq. 19 is linear in u), the rejected futures, the command, the record."""
    kk = table[side[m], design[m]]
    x0, x1, x2, x3 = x[0, m], x[1, m], x[2, m], x[3, m]
    if applied != planned:
        x0, x1, x2, x3 = _correct(x0, x1, x2, x3, applied - planned, kk)
    x[0, m] = x0
    x[1, m] = x1
    x[2, m] = x2
    x[3, m] = x3
    # -- the rejected futures, from the estimate as the next sample starts from it
    _rejected(applied, u_prev[m], held, ramp)
    total = _seal_load(x1, load[m], gains)
    ob[rows[_HELD], i, m] = _predict(x0, x1, x2, x3, held, total, kk)
    ob[rows[_RAMPED], i, m] = _predict(x0, x1, x2, x3, ramp, total, kk)
    u_prev[m] = applied
    cmd[m, cmd_col] = applied
    _record(ob, rows, i, m, t_s, pred, x2 - x3, load[m], y0, y1, y2, y_x, applied)


@njit(cache=False)
def _scratch(n_ref, d, n_future):
    return (
        np.empty(n_ref),
        np.empty(n_ref + 1),
        np.empty(n_ref + 2 + 2 * d),
        np.empty(n_ref + 1),
        np.empty(n_future),
    )


@njit(cache=False)
def _write_io(io, m, t_s, planned, pred, y0, y1, y2, y_x, x, load):
    """Machine ``m``'s row of :data:`IO_COLUMNS` (the joystick's are the caller's)."""
    r = io[m]
    r[_IO_T] = t_s
    r[_IO_V], r[_IO_PA], r[_IO_PB], r[_IO_X] = y0, y1, y2, y_x
    r[_IO_FF], r[_IO_PRED] = planned, pred
    r[_IO_DPH] = x[2, m] - x[3, m]
    r[_IO_LOAD] = load[m]


@njit(cache=False)
def _read_io(io, m):
    r = io[m]
    return r[_IO_FF], r[_IO_PRED], r[_IO_V], r[_IO_PA], r[_IO_PB], r[_IO_X]


def _make_sample(source_hash: str) -> Any:
    def control_sample(
        i,
        t_s,
        act,
        act_index,
        length,
        lift,
        retracted,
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
        phase,
    ):
        """Sample ``i`` (at ``t_s``) of every machine (the module docstring; ``cmd[:, cmd_col]``
        receives the commands, ``ob[rows[c], i]`` each column c of :data:`SAMPLE_COLUMNS`).
        ``phase`` 0: all of it; 1: up to the command, into ``io`` (:data:`IO_COLUMNS`); 2: from
        the command in ``io[:, -1]`` on."""
        if len(source_hash) == 0:  # never: the hash is in the closure for the cache key
            return
        n_machines = x.shape[1]
        n_future = plan_future.shape[2]
        scratch = _scratch(ref.shape[1], hist.shape[1], n_future)
        held = np.empty(n_future)
        ramp = np.empty(n_future)
        last = io.shape[1] - 1
        for m in range(n_machines):
            if phase != 2:
                planned, pred, y0, y1, y2, y_x = _front(
                    m,
                    i,
                    act,
                    act_index,
                    length,
                    lift,
                    retracted,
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
                    scratch,
                )
            else:
                planned, pred, y0, y1, y2, y_x = _read_io(io, m)
            if phase == 1:
                _write_io(io, m, t_s, planned, pred, y0, y1, y2, y_x, x, load)
                continue
            # -- the command: governed on the prediction (the predictive built-in) or given
            if phase == 2:
                applied = io[m, last]
            elif predictive:
                applied = _govern(planned, y1 - y2, pred, ctl[m], ctl_c)
            else:
                applied = planned
            _back(
                m,
                i,
                t_s,
                planned,
                applied,
                pred,
                y0,
                y1,
                y2,
                y_x,
                x,
                load,
                side,
                design,
                table,
                gains,
                u_prev,
                cmd,
                cmd_col,
                ob,
                rows,
                held,
                ramp,
            )

    return control_sample


#: The compiled sample's arguments between ``t_s`` and ``phase``, as :class:`ControlSample`
#: holds them (:attr:`ControlSample.arguments`).
SAMPLE_ARGUMENTS = (
    "act",
    "act_index",
    "length",
    "lift",
    "retracted",
    "draws",
    "sensor_c",
    "predictive",
    "joy",
    "plan_now",
    "plan_future",
    "ref",
    "hist",
    "ctl",
    "ctl_c",
    "x",
    "integral",
    "load",
    "side",
    "design",
    "table",
    "gains",
    "schedule",
    "grid",
    "u_prev",
    "cmd",
    "cmd_col",
    "ob",
    "rows",
    "io",
)


def _compiled(fn: Any) -> Any:
    try:
        # nogil: fleets on threads run their samples side by side
        return njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # no writable cache directory: compiled each process
        return njit(cache=False, nogil=True)(fn)


_control_sample = _compiled(_make_sample(_source_hash()))


class ControlSample:
    """The control sample of ``N`` machines over a run of ``n_samples`` samples, recording the
    observer channel into ``ob`` (one (n_samples, N) block per signal of
    ``signals.names("observer")``). ``act`` and ``length`` are MjData's act and
    actuator_length (views, read in place at every sample); machine i's circuit state j is
    ``act[act_index[j, i]]`` and its cylinder length ``length[lift[i]]``. The commands go
    to column ``col`` of ``slots`` (N, width) if ``command_out = (slots, col)`` is given
    (the compiled actuators' command slots: no copy).

    ``controller`` is a built-in: its plan is what the observer is told is coming. With
    ``external`` the command is not the built-in's: :meth:`front` runs the sample up to the
    command and fills :attr:`io` (:data:`IO_COLUMNS`, one row per machine), the caller writes
    the command into ``io[:, -1]``, and :meth:`back` runs the rest (the same compiled
    function, so a built-in's command handed back gives the built-in's bits)."""

    def __init__(
        self,
        controller: BaselineVelocityController,
        observer: BatchedObserver,
        sensors: SensorArray,
        joystick: np.ndarray,
        n_ref: int,
        ob: np.ndarray,
        plant: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float],
        command_out: tuple[np.ndarray, int] | None = None,
        external: bool = False,
    ) -> None:
        n_machines, n_future = observer.n_machines, observer.n - 1
        self.observer = observer
        self.sensors = sensors
        self.plant = plant
        self.external = external
        if type(controller) not in (BaselineVelocityController, PredictiveVelocityController):
            # the sample runs these two compiled; a subclass's Python would be ignored
            raise TypeError(
                f"{type(controller).__name__}: the control sample runs the baseline and the "
                "predictive controller compiled; another controller runs through the "
                "interface of skidsteer/run/controller.py"
            )
        self.predictive = type(controller) is PredictiveVelocityController
        # the joystick as the controller reads it at each sample: (1 or N, n_samples)
        joy = np.atleast_2d(sensors.joystick(slice(None), joystick))
        # and as the reference delay line hands it on (zeros until it is full)
        self.joystick_read = joy
        self.joystick_delayed = np.concatenate(
            [np.zeros((joy.shape[0], n_ref)), joy[:, : joy.shape[1] - n_ref]], axis=1
        )
        if self.predictive:
            joy = np.ascontiguousarray(joy)
            plan_now, plan_future = np.zeros((0, 1)), np.zeros((0, 1, n_future))
            d, ctl_c = controller.history_samples, controller.constants
        else:
            # the baseline's plan depends on the joystick alone: the whole run's, at once
            plan_now, plan_future = controller.planned_rows(joy, n_ref, n_future)
            joy, d, n_ref, ctl_c = np.zeros((1, 0)), 0, 0, ()  # none read
        #: the predictive plan's state rows (PC_*), which its governor shares
        self.plan_state = ctl = np.zeros((n_machines, PC_STATE))
        ctl[:, PC_SCALE] = 1.0
        self.plan_constants = ctl_c
        draws = sensors.draws if sensors.draws.shape[2] >= 4 else np.zeros((1, 1, 4))
        # the command applied from this sample on: where the actuators read it, if given
        # (one array layout for a machine or many: the sample compiles once)
        slots, col = (np.zeros((n_machines, 1)), 0) if command_out is None else command_out
        self.cmd = slots[:, col]
        self.io = np.zeros((n_machines, len(IO_COLUMNS) + 1))
        names = signals.names("observer")
        rows = np.array([names.index(c) for c in SAMPLE_COLUMNS], dtype=np.intp)
        act, act_index, length, lift, retracted_m = plant
        o = observer
        self._args = (
            *(act, act_index, length, lift, retracted_m),
            *(draws, np.array(sensors.constants())),
            *(self.predictive, joy, plan_now, plan_future),
            *(np.zeros((n_machines, n_ref)), np.zeros((n_machines, d)), ctl, np.array(ctl_c)),
            *(o.x, o.integral, o.load, o.side, o.design, o.table, o.gains),
            *(o.schedule_table, o.grid),
            *(np.zeros(n_machines), slots, col, ob, rows, self.io),
        )

    @property
    def arguments(self) -> tuple[Any, ...]:
        """The compiled sample's arguments (:data:`SAMPLE_ARGUMENTS`): the arrays it reads and
        writes in place, which the control callback reaches by address."""
        return self._args

    def start(self) -> None:
        """Start the observers on the first reading (sample 0), if not yet started."""
        self._start(0)

    def _start(self, i: int) -> None:
        if not self.observer.started:
            act, act_index, length, lift, retracted_m = self.plant
            s = act[act_index]
            y = self.sensors.measure(i, s[DISP], s[P_A], s[P_B], length[lift] - retracted_m)
            self.observer.start(*y[:3])

    def run(self, i: int, t_s: float) -> np.ndarray:
        """Sample ``i`` at ``t_s`` of every machine; returns the commands to apply (N,)."""
        self._start(i)
        _control_sample(i, t_s, *self._args, 0)
        return self.cmd

    def front(self, i: int, t_s: float) -> np.ndarray:
        """Sample ``i`` up to the command: :attr:`io` filled (the joystick columns too)."""
        self._start(i)
        _control_sample(i, t_s, *self._args, 1)
        io = self.io
        io[:, _IO_J] = self.joystick_read[:, i]
        io[:, _IO_JD] = self.joystick_delayed[:, i]
        return io

    def back(self, i: int, t_s: float) -> np.ndarray:
        """Sample ``i`` from the command in ``io[:, -1]`` on; returns the commands (N,)."""
        _control_sample(i, t_s, *self._args, 2)
        return self.cmd
