"""The MuJoCo coupling: hydraulic states in ``MjData.act``, cylinder force through the bias.

The lift actuators are turned into user-dynamics actuators (see
:func:`hydraulic_actuator_spec`): the first one carries the circuit state as its activation
(``actdim`` = N_STATES), both get ``biastype="user"`` and zero gain. In ``mjcb_act_dyn`` the
circuit is advanced by one linearly-implicit step and ``act_dot`` is set to
(x_next - x) / dt, so MuJoCo's own Euler update of ``act`` lands exactly on that step; in
``mjcb_act_bias`` each cylinder receives its share of the net force at the current state.

MuJoCo's callbacks are process-global: one dispatcher serves every installed actuator and
finds it by the ``MjData`` and the actuator id it is called with, so one model may carry
several circuits (a fleet of machines in :mod:`skidsteer.run.batch`). MuJoCo refuses to compile a
model while act callbacks are installed, so compile first, then install.

Two backends run the same step (:func:`hydraulics.actuator_step.make_actuator_step`):
``native=False`` calls it on Python floats from Python callbacks (the readable reference);
``native=True`` installs the numba-compiled callback of :mod:`hydraulics.native`, which
MuJoCo calls as C (bit-identical, several times faster). One backend at a time per process.

Either backend can log each step from inside the callback (:meth:`HydraulicActuator.start_log`):
the circuit state and any MjData values (probes) as MuJoCo saw them in that step, so that
``mj_step(m, d, nstep=N)`` needs no Python between the steps.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from hydraulics.actuator_step import MAX_PROBES, make_actuator_step
from hydraulics.circuit import (
    N_STATES,
    HydraulicParams,
    cylinder_force_kernel,
    step_constants,
    step_kernel,
)

_actuator_step = make_actuator_step(cylinder_force_kernel, step_kernel)


def hydraulic_actuator_spec(spec: mujoco.MjSpec, actuator_names: Sequence[str]) -> None:
    """Turn force-controlled tendon actuators into the hydraulic pair (edits ``spec``)."""
    for i, name in enumerate(actuator_names):
        act = spec.actuator(name)
        act.gainprm[0] = 0.0
        act.biastype = mujoco.mjtBias.mjBIAS_USER
        if i == 0:
            act.dyntype = mujoco.mjtDyn.mjDYN_USER
            act.actdim = N_STATES


# id(MjData) -> {actuator id: the Python-backend actuator driving it}
_REGISTRY: dict[int, dict[int, weakref.ref]] = {}
_NATIVE: set[int] = set()  # MjData ids with an installed native actuator
_BACKEND: str | None = None
# Installing and removing touch process-global tables: one thread at a time (re-entrant: a
# collected actuator's finalizer may run inside a locked section).
_LOCK = threading.RLock()


def _lookup(d: mujoco.MjData, actuator_id: int) -> HydraulicActuator | None:
    routes = _REGISTRY.get(id(d))
    ref = routes.get(actuator_id) if routes is not None else None
    return ref() if ref is not None else None


def _dispatch_dyn(m: mujoco.MjModel, d: mujoco.MjData, actuator_id: int) -> float:
    actuator = _lookup(d, actuator_id)
    if actuator is not None and actuator_id == actuator.state_actuator_id:
        actuator.advance(d)
    return 0.0


def _dispatch_bias(m: mujoco.MjModel, d: mujoco.MjData, actuator_id: int) -> float:
    actuator = _lookup(d, actuator_id)
    if actuator is None:
        return 0.0
    return actuator.force_per_cylinder_n


def _drop_python(data_id: int, actuator: HydraulicActuator | None) -> None:
    """Take ``actuator``'s routes (None: the collected ones) out of the Python registry."""
    routes = _REGISTRY.get(data_id, {})
    for a in [a for a, ref in routes.items() if ref() is actuator]:
        del routes[a]
    if not routes:
        _REGISTRY.pop(data_id, None)


def python_backend_installed() -> bool:
    """Whether a Python-callback actuator is installed: MuJoCo then cannot compile a model
    (it calls the act callbacks while compiling, and they cannot take its scratch data)."""
    return _BACKEND == "python" and bool(_REGISTRY)


def _release_native(nat, data: mujoco.MjData, int_slot: np.ndarray) -> None:
    with _LOCK:
        _release_native_locked(nat, data, int_slot)


def _release_native_locked(nat, data: mujoco.MjData, int_slot: np.ndarray) -> None:
    global _BACKEND
    nat.unregister(data, int_slot)
    if not nat.registered(data):
        _NATIVE.discard(id(data))
    if not _REGISTRY and not _NATIVE:
        mujoco.set_mjcb_act_dyn(None)
        mujoco.set_mjcb_act_bias(None)
        _BACKEND = None


class HydraulicActuator:
    """Integrates the circuit for one (model, data) and applies its force to the lift tendons.

    ``disp_cmd_m3`` is the input V_d, set by the controller before each ``mj_step``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        params: HydraulicParams,
        actuator_names: Sequence[str],
        retracted_length_m: float,
        native: bool = False,
        *,
        slots: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.model = model
        self.data = data
        self._params = params
        ids = [int(model.actuator(n).id) for n in actuator_names]
        self.state_actuator_id = ids[0]
        self.force_actuator_ids = ids
        self.act_adr = int(model.actuator_actadr[ids[0]])
        if int(model.actuator_actnum[ids[0]]) != N_STATES:
            raise ValueError(
                f"actuator {actuator_names[0]!r} has actdim {model.actuator_actnum[ids[0]]}, "
                f"expected {N_STATES}; build the model with hydraulic_actuator_spec()"
            )
        self.retracted_length_m = retracted_length_m
        self.native = bool(native)
        self._disp_cmd_m3 = 0.0
        self.dt_s = float(model.opt.timestep)
        self._force_n = 0.0
        self._force_per_cylinder_n = 0.0
        self._n_cyl = len(ids)
        self._last_time = math.nan  # of the last step (none yet)
        self._last_v = 0.0
        self._worst_error = 0.0
        self._missed_at = math.nan
        # Views into MjData (its buffers never move): the callback reads and writes through
        # these instead of asking the binding for a new array on every step.
        self._act = data.act[self.act_adr : self.act_adr + N_STATES]
        self._act_dot = data.act_dot[self.act_adr : self.act_adr + N_STATES]
        self._length = data.actuator_length
        self._velocity = data.actuator_velocity
        self._log: np.ndarray | None = None
        self._log_row = 0
        self._probes: list[tuple[np.ndarray, int]] = []
        self._finalizer: weakref.finalize | None = None
        if self.native:
            self._native_slots(slots)

    def _native_slots(self, slots: tuple[np.ndarray, np.ndarray] | None) -> None:
        from hydraulics import native as nat

        self._nat = nat
        if slots is None:
            i = np.zeros(nat.I_SIZE, dtype=np.int64)
            f = np.zeros(nat.F_SIZE)
        else:  # rows of the caller's arrays: a fleet sets every command in one write
            i, f = slots
            if (
                i.shape != (nat.I_SIZE,)
                or i.dtype != np.int64
                or f.shape != (nat.F_SIZE,)
                or f.dtype != np.float64
                or not (i.flags.c_contiguous and f.flags.c_contiguous)
            ):
                raise ValueError(
                    f"slots must be contiguous int64 ({nat.I_SIZE},) and float64 "
                    f"({nat.F_SIZE},) arrays, got {i.dtype}{i.shape} and {f.dtype}{f.shape}"
                )
            i[:] = 0
            f[:] = 0.0
        sid = self.state_actuator_id
        i[nat.I_STATE_ID] = sid
        i[nat.I_ACT] = self._act.ctypes.data
        i[nat.I_ACT_DOT] = self._act_dot.ctypes.data
        i[nat.I_LENGTH] = self._length.ctypes.data + 8 * sid
        i[nat.I_VELOCITY] = self._velocity.ctypes.data + 8 * sid
        i[nat.I_TIME] = nat.time_address(self.data)
        c = step_constants(self.params)
        f[nat.F_CONST : nat.F_CONST + len(c)] = c
        f[nat.F_LAST_TIME] = math.nan
        f[nat.F_MISSED_AT] = math.nan
        f[nat.F_DT] = self.dt_s
        f[nat.F_RETRACTED] = self.retracted_length_m
        f[nat.F_N_CYL] = self._n_cyl
        self._islot, self._fslot = i, f

    @property
    def params(self) -> HydraulicParams:
        """The circuit's parameters, fixed for the actuator's life (the compiled callback holds
        their step constants; build a new actuator to change them)."""
        return self._params

    # -- inputs and outputs -------------------------------------------------------------------
    @property
    def disp_cmd_m3(self) -> float:
        """V_d, the displacement command held over the next steps."""
        return float(self._fslot[self._nat.F_CMD]) if self.native else self._disp_cmd_m3

    @disp_cmd_m3.setter
    def disp_cmd_m3(self, value: float) -> None:
        if self.native:
            self._fslot[self._nat.F_CMD] = value
        else:
            self._disp_cmd_m3 = value

    @property
    def force_n(self) -> float:
        """Net cylinder force of the last step [N]."""
        return float(self._fslot[self._nat.F_FORCE]) if self.native else self._force_n

    @property
    def force_per_cylinder_n(self) -> float:
        if self.native:
            return float(self._fslot[self._nat.F_FORCE_PER_CYL])
        return self._force_per_cylinder_n

    @property
    def worst_step_error(self) -> float:
        """The largest error of any step so far as a fraction of its tolerance
        (hydraulics.step_error): at most 1 while every step met it."""
        if self.native:
            return float(self._fslot[self._nat.F_WORST_ERROR])
        return self._worst_error

    @property
    def tolerance_missed_at_s(self) -> float:
        """The time of the first step that missed its tolerance even in its finest
        sub-steps; NaN while none has."""
        if self.native:
            return float(self._fslot[self._nat.F_MISSED_AT])
        return self._missed_at

    # -- logging from the callback ------------------------------------------------------------
    def start_log(
        self,
        rows: int,
        probes: Sequence[tuple[np.ndarray, int]] = (),
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Log every following step: row k holds the circuit state entering step k, then
        ``array[index]`` of each probe as it is during step k (positions and velocities at
        the step's start, and what MuJoCo computed from them). ``array`` must be a
        contiguous float64 view of MjData memory. Returns the (rows, N_STATES + probes)
        buffer (``out`` when given: a C-contiguous float64 array of that shape, e.g. one
        machine's block of a fleet's log); rows beyond ``rows`` are not written."""
        if len(probes) > MAX_PROBES:
            raise ValueError(f"{len(probes)} probes: at most {MAX_PROBES}")
        for arr, index in probes:
            if arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.ndim != 1:
                raise ValueError("probes must be contiguous 1-D float64 views of MjData")
            if not 0 <= index < arr.size:
                raise ValueError(f"probe index {index} outside 0..{arr.size - 1}")
        shape = (rows, N_STATES + len(probes))
        if out is None:
            log = np.zeros(shape)
        elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be a C-contiguous float64 array of shape {shape}, got "
                f"{out.dtype}{out.shape}"
            )
        else:
            log = out
        self._log, self._log_row, self._probes = log, 0, list(probes)
        if self.native:
            nat, i = self._nat, self._islot
            i[nat.I_LOG_ROW] = 0
            i[nat.I_LOG_ROWS] = rows
            i[nat.I_LOG_COLS] = log.shape[1]
            i[nat.I_N_PROBES] = len(probes)
            for j, (arr, index) in enumerate(probes):
                i[nat.I_PROBES + j] = arr.ctypes.data + 8 * index
            i[nat.I_LOG] = log.ctypes.data
        return log

    def stop_log(self) -> int:
        """Stop logging; the number of rows written."""
        if self.native:
            self._islot[self._nat.I_LOG] = 0
            self._log_row = int(self._islot[self._nat.I_LOG_ROW])
        self._log = None
        return self._log_row

    # -- state access -------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """View of the circuit state inside ``MjData.act``."""
        return self.data.act[self.act_adr : self.act_adr + N_STATES]

    def set_state(self, state: np.ndarray) -> None:
        self.data.act[self.act_adr : self.act_adr + N_STATES] = state

    def piston(self, d: mujoco.MjData) -> tuple[float, float]:
        i = self.state_actuator_id
        return float(d.actuator_length[i]) - self.retracted_length_m, float(d.actuator_velocity[i])

    # -- the callback body --------------------------------------------------------------------
    def advance(self, d: mujoco.MjData) -> None:
        """Advance the circuit one step from the present ``d`` (plain floats: the fast path)."""
        i = self.state_actuator_id
        x = float(self._length[i]) - self.retracted_length_m
        v = float(self._velocity[i])
        s0, s1, s2, s3, s4, s5, s6, s7 = self._act.tolist()
        t = d.time
        force, per_cylinder, *rates, err = _actuator_step(
            *(s0, s1, s2, s3, s4, s5, s6, s7),
            *(float(self._disp_cmd_m3), x, v, t, self._last_time, self._last_v),
            *(self.dt_s, float(self._n_cyl), step_constants(self.params)),  # cached per params
        )
        self._force_n, self._force_per_cylinder_n = force, per_cylinder
        self._last_time, self._last_v = t, v
        self._act_dot[:] = rates
        if err > self._worst_error:
            self._worst_error = err
            if err > 1.0 and math.isnan(self._missed_at):
                self._missed_at = t
        log = self._log
        if log is not None and self._log_row < log.shape[0]:
            row = log[self._log_row]
            row[:N_STATES] = (s0, s1, s2, s3, s4, s5, s6, s7)
            for j, (arr, index) in enumerate(self._probes):
                row[N_STATES + j] = arr[index]
            self._log_row += 1

    # -- installation -------------------------------------------------------------------------
    def install(self) -> HydraulicActuator:
        with _LOCK:
            return self._install()

    def _install(self) -> HydraulicActuator:
        global _BACKEND
        backend = "native" if self.native else "python"
        for key in list(_REGISTRY):
            _drop_python(key, None)  # collected while installed
        if _BACKEND == "python" and not _REGISTRY:
            _BACKEND = None
        if _BACKEND not in (None, backend):
            raise RuntimeError(
                f"a {_BACKEND} hydraulic actuator is installed; MuJoCo's callbacks are "
                f"process-global, so a {backend} one cannot run beside it"
            )
        _BACKEND = backend
        if self.native:
            self._nat.register(
                self.data, self.model.nu, self.force_actuator_ids, self._islot, self._fslot
            )
            dyn, bias = self._nat.callbacks()
            _NATIVE.add(id(self.data))
            # A slot left in the table after its actuator is gone would be read by the next
            # MjData at that address: take it out when the actuator is collected (only its
            # own slot; uninstall detaches this).
            if self._finalizer is None or not self._finalizer.alive:
                self._finalizer = weakref.finalize(
                    self, _release_native, self._nat, self.data, self._islot
                )
        else:
            routes = _REGISTRY.setdefault(id(self.data), {})
            for a in self.force_actuator_ids:
                routes[a] = weakref.ref(self)
            dyn, bias = _dispatch_dyn, _dispatch_bias
        mujoco.set_mjcb_act_dyn(dyn)
        mujoco.set_mjcb_act_bias(bias)
        return self

    def uninstall(self) -> None:
        with _LOCK:
            self._uninstall()

    def _uninstall(self) -> None:
        global _BACKEND
        if self.native:
            if self._finalizer is not None:
                self._finalizer.detach()
                self._finalizer = None
            self._nat.unregister(self.data, self._islot)
            if not self._nat.registered(self.data):
                _NATIVE.discard(id(self.data))
        else:
            _drop_python(id(self.data), self)
        if not _REGISTRY and not _NATIVE:
            mujoco.set_mjcb_act_dyn(None)
            mujoco.set_mjcb_act_bias(None)
            _BACKEND = None

    def __enter__(self) -> HydraulicActuator:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.uninstall()
