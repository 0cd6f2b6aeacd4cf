"""The controller interface: what a controller of your own sees at each sample, and returns.

At every control sample (``control.period_s``, 5 ms) the run loop hands a controller what the
machine measures and what the observer knows, as :class:`ControlInputs` (arrays over the
machines of the run, shape (N,)), and takes back the pump displacement command V_d [m^3/rev]
of each machine, limited to +-V_max. A controller is an object with ``command_m3(inputs)``;
``start(setup)`` is called once per run before the first sample (reset its state there)::

    class HalfSpeed(Controller):
        name = "half-speed"

        def command_m3(self, s):
            return 0.5 * s.feedforward_m3

    run = simulate("lower-fast", controller=HalfSpeed())       # or "mymodule:HalfSpeed"

The built-in controllers run compiled inside the sample (:mod:`skidsteer.run.control_sample`);
:class:`BaselineController` and :class:`PredictiveController` are the same two through this
interface, with the same bits. A numba function runs through :class:`CompiledController`,
called once per sample over all machines. The observer is told, as the known future, the
plan of the built-in named by the controller's ``plan`` (the baseline's I/IV mapping of the
delayed joystick unless it says ``"predictive"``), and then the command actually applied
(Eq. 19 is linear in u).

A controller object given to a run is copied for it (``copy.deepcopy``), so runs side by side
never share its state, and the object passed stays as it was.
"""

from __future__ import annotations

import copy
import importlib
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from skidsteer.run.control import (
    BaselineVelocityController,
    PredictiveVelocityController,
    predictive_govern,
)
from skidsteer.run.control_sample import IO_COLUMNS
from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import CONTROLLERS, is_controller_spec

#: The built-in controllers, compiled into the control sample.
BUILT_IN = CONTROLLERS


class ControllerError(ValueError):
    """A controller that cannot be found, or a command that is not a number."""


@dataclass(frozen=True)
class ControllerSetup:
    """What a controller is told once per run, before its first sample."""

    n_machines: int
    params: RunParams  # the nominal parameters (the machine may differ: plant_overrides)
    period_s: float  # the control sample's period T
    displacement_max_m3: float  # V_max [m^3/rev]; commands are limited to +-this
    velocity_max_mps: float  # the joystick's full scale as a cylinder speed (I/IV mapping)
    #: The predictive plan's state rows (N, PC_STATE) and constants, when ``plan`` is it.
    plan_state: np.ndarray
    plan_constants: tuple[float, ...]


class ControlInputs:
    """One sample's inputs of every machine: arrays (N,), views of the run's ``io`` rows
    (:data:`~skidsteer.run.control_sample.IO_COLUMNS`; a controller must not keep them
    past its call).

    Measured: ``disp_meas_m3`` (V), ``p_a_meas_pa``, ``p_b_meas_pa``, ``dp_meas_pa``,
    ``x_meas_m``; the operator: ``joystick`` as read now and ``joystick_delayed`` as the
    reference delay line hands it on (-1 .. 1, lifting positive); ``feedforward_m3`` the
    plan's command for now (the baseline's: A_p v_d / n of the delayed joystick, Eq. 1);
    the observer: ``dp_hat_pa`` (its estimate), ``load_force_hat_n`` (Eq. 21-23) and
    ``dp_pred_pa``, dp(k+n) predicted for the plan (Eq. 20). ``t_s`` and ``sample`` are
    the sample's time and index."""

    def __init__(self, io: np.ndarray) -> None:
        self.io = io
        self.t_s = 0.0
        self.sample = 0
        for j, name in enumerate(IO_COLUMNS[1:], start=1):
            setattr(self, name, io[:, j])

    @property
    def dp_meas_pa(self) -> np.ndarray:
        return self.p_a_meas_pa - self.p_b_meas_pa


class Controller:
    """The interface: override :meth:`command_m3` (and :meth:`start` for state)."""

    name = "custom"
    #: The built-in plan the observer predicts: "baseline" or "predictive".
    plan = "baseline"

    def start(self, setup: ControllerSetup) -> None:
        """Called once per run before its first sample."""
        self.setup = setup

    def command_m3(self, s: ControlInputs) -> np.ndarray | float:
        """V_d [m^3/rev] of every machine (N,), or one value for all."""
        raise NotImplementedError


class BaselineController(Controller):
    """The built-in baseline through the interface: V_d = A_p v_d / n (Eq. 1, I/IV) of the
    delayed joystick, which is the plan the sample hands over."""

    name = "baseline"

    def command_m3(self, s: ControlInputs) -> np.ndarray:
        return s.feedforward_m3.copy()


class PredictiveController(Controller):
    """The built-in predictive controller through the interface: the sample plans it
    (:func:`~skidsteer.run.control.predictive_plan`), the governor
    (:func:`~skidsteer.run.control.predictive_govern`) runs here, in Python on floats, per
    machine on the plan's shared state rows: the compiled sample's operations."""

    name = "predictive"
    plan = "predictive"

    def command_m3(self, s: ControlInputs) -> np.ndarray:
        st, c = self.setup.plan_state, self.setup.plan_constants
        ff, p_a, p_b, pred = (
            a.tolist() for a in (s.feedforward_m3, s.p_a_meas_pa, s.p_b_meas_pa, s.dp_pred_pa)
        )
        return np.array(
            [predictive_govern(ff[m], p_a[m] - p_b[m], pred[m], st[m], c) for m in range(len(ff))]
        )


class CompiledController(Controller):
    """A numba-compiled controller: ``kernel(io, state, constants, out)`` writes V_d of
    every machine into ``out`` (N,), reading the inputs from ``io`` (N, len(IO_COLUMNS) + 1)
    by column (:data:`~skidsteer.run.control_sample.IO_COLUMNS`) and keeping its own
    ``state`` (N, n_state), zeroed at each run's start. One call per sample for all
    machines: the loop over machines runs compiled."""

    def __init__(
        self,
        kernel: Callable[..., None],
        n_state: int,
        constants: tuple[float, ...] = (),
        name: str = "compiled",
    ) -> None:
        self.kernel = kernel
        self.n_state = n_state
        self.constants = np.array(constants, dtype=float)
        self.name = name

    def start(self, setup: ControllerSetup) -> None:
        super().start(setup)
        self.state = np.zeros((setup.n_machines, self.n_state))
        self.out = np.zeros(setup.n_machines)

    def command_m3(self, s: ControlInputs) -> np.ndarray:
        self.kernel(s.io, self.state, self.constants, self.out)
        return self.out

    def __deepcopy__(self, memo: dict[int, Any]) -> CompiledController:
        # the kernel is shared (a compiled function holds no state); the rest is copied
        new = CompiledController(self.kernel, self.n_state, (), self.name)
        new.constants = self.constants.copy()
        return new


def _import(spec: str) -> Any:
    module, _, attr = spec.partition(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        here = os.getcwd()
        if exc.name != module.split(".")[0] or here in sys.path:
            raise ControllerError(f"controller {spec!r}: {exc}") from None
        sys.path.insert(0, here)  # a module of the working directory, as `python -m` finds
        return _import(spec)
    except Exception as exc:  # noqa: BLE001 - the user's module: any failure is reported
        raise ControllerError(f"controller {spec!r}: importing {module}: {exc}") from None
    try:
        return getattr(mod, attr)
    except AttributeError:
        raise ControllerError(f"controller {spec!r}: {module} has no {attr!r}") from None


def resolve(spec: object) -> Controller | None:
    """The controller a run uses: None for a built-in (compiled in the sample), else a
    fresh object: ``module:Name`` imported (a class or factory is called without
    arguments), an object copied."""
    if isinstance(spec, str):
        if spec in BUILT_IN:
            return None
        if not is_controller_spec(spec):
            raise ControllerError(
                f"controller {spec!r}: give {' or '.join(BUILT_IN)}, or module:Name"
            )
        found = _import(spec)
        if callable(found) and not hasattr(found, "command_m3"):
            found = found()
        elif isinstance(found, type):
            found = found()
        obj = found
    else:
        obj = copy.deepcopy(spec)
    if not callable(getattr(obj, "command_m3", None)):
        raise ControllerError(f"controller {spec!r}: it has no command_m3(inputs) method")
    if getattr(obj, "plan", "baseline") not in BUILT_IN:
        raise ControllerError(
            f"controller {spec!r}: plan={obj.plan!r}; allowed: {', '.join(BUILT_IN)}"
        )
    return obj


def controller_name(spec: object) -> str:
    """The name a run records for its controller."""
    if isinstance(spec, str):
        return spec
    return str(getattr(spec, "name", type(spec).__name__))


def checked_command(value: object, n: int, name: str, t_s: float, vmax: float) -> np.ndarray:
    """The command of ``n`` machines as floats (N,), limited to +-``vmax``; a command that
    is not a finite number is a :class:`ControllerError` naming the controller and time."""
    try:
        u = value  # an array of floats per machine, as most return, taken as it is
        if type(u) is not np.ndarray or u.shape != (n,) or u.dtype != np.float64:
            u = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    except (TypeError, ValueError):
        raise ControllerError(
            f"controller {name!r} at t={t_s:.3f} s returned {value!r}: give V_d [m^3/rev], "
            f"one per machine ({n})"
        ) from None
    if not np.isfinite(u).all():
        m = int(np.argmax(~np.isfinite(u)))
        raise ControllerError(
            f"controller {name!r} at t={t_s:.3f} s returned {float(u[m])!r} for machine {m}: "
            "V_d must be a finite number"
        )
    return np.minimum(np.maximum(u, -vmax), vmax)


def plan_controller(user: Controller, params: RunParams) -> BaselineVelocityController:
    """The built-in whose plan the observer is told beside ``user``'s commands."""
    hp, cp = params.hydraulics, params.control
    if getattr(user, "plan", "baseline") == "predictive":
        return PredictiveVelocityController(hp, cp, params.predictive)
    return BaselineVelocityController(hp, cp)


def setup_for(plan: Any, sample: Any, params: RunParams) -> ControllerSetup:
    """The :class:`ControllerSetup` of a run of ``sample``'s machines."""
    return ControllerSetup(
        n_machines=sample.io.shape[0],
        params=params,
        period_s=params.control.period_s,
        displacement_max_m3=params.hydraulics.pump.displacement_max_m3,
        velocity_max_mps=plan.velocity_max_mps,
        plan_state=sample.plan_state,
        plan_constants=tuple(sample.plan_constants),
    )


__all__ = [
    "BUILT_IN",
    "BaselineController",
    "CompiledController",
    "ControlInputs",
    "Controller",
    "ControllerError",
    "ControllerSetup",
    "checked_command",
    "controller_name",
    "resolve",
]
