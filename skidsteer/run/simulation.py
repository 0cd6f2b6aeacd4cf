"""The run loop, one for one machine or many: operator -> delay -> control -> pump -> MuJoCo,
with sensors, the observer and logging.

One plant step per ``simulation.timestep_s`` (1 ms); the digital controller (and the observer)
every ``control.period_s`` (5 ms), holding V_d in between (zero-order hold). The machines are
a :class:`~skidsteer.machine.fleet.Fleet` (one MjModel, one circuit per machine, served by the
compiled actuator callback), and the run happens inside MuJoCo: its control callback
(:mod:`skidsteer.run.control_callback`) runs the control samples, the /tf samples and the
transport delay, so one ``mj_step(nstep=...)`` advances every machine through a tenth of a
simulated second (through one control period where a controller of the interface, in Python,
gives the commands). :func:`simulate` is the fleet of one;
:func:`skidsteer.run.batch.simulate_batch` runs many, and each of its runs is the one
:func:`simulate` returns, bit for bit (see :class:`BatchEndStopWarning` for the one exception).

The control sample of every machine is one compiled call (:mod:`skidsteer.run.control_sample`:
sensors, controller, observer, governor, baselines), so no Python runs per machine or per step.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
import numbers
import time
import warnings
from collections.abc import Callable, Generator, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import mujoco
import numpy as np

from hydraulics.actuator import HydraulicActuator
from hydraulics.circuit import (
    DISP,
    N_STATES,
    P_A,
    P_B,
    P_L,
    R_A,
    R_B,
    S_A,
    S_B,
    HydraulicParams,
    cylinder_force,
    flows,
    quadrant,
)
from hydraulics.friction import friction_force
from observer.alarms import measurement_noise_std, observer_alarm, observer_prediction_sigma_pa
from observer.batched import BatchedObserver
from observer.predictive import KinematicSchedule, PredictiveObserver
from skidsteer import signals
from skidsteer.machine.fleet import Fleet
from skidsteer.machine.multibody import PAYLOAD_MAX_KG, Machine
from skidsteer.machine.plant import holding_state
from skidsteer.machine.timers import stage_timers
from skidsteer.run import control_callback
from skidsteer.run.control import (
    BaselineVelocityController,
    PredictiveVelocityController,
    samples,
)
from skidsteer.run.control_sample import SAMPLE_ARGUMENTS, ControlSample
from skidsteer.run.controller import (
    ControlInputs,
    ControllerError,
    ControllerSetup,
    checked_command,
    controller_name,
    plan_controller,
    setup_for,
)
from skidsteer.run.controller import resolve as resolve_controller
from skidsteer.run.energy import energy_balance
from skidsteer.run.guard import PhysicsGuard, check_finite, check_step_tolerance
from skidsteer.run.params import RunParams
from skidsteer.run.scenarios import Scenario, resolve, with_payload
from skidsteer.run.sensors import SensorArray
from skidsteer.signals import TF_BODIES

BOOM_SIGNALS = signals.names("boom")
OBSERVER_SIGNALS = signals.names("observer")
_OBSERVER_BOOLS = tuple(s.name for s in signals.channel("observer") if s.kind == "bool")


@dataclass
class Run:
    """The result of one run: signals as numpy arrays plus everything needed to reproduce it."""

    scenario: Scenario
    params: RunParams
    seed: int
    boom: dict[str, np.ndarray]
    tf_t_s: np.ndarray
    tf_bodies: tuple[str, ...]
    tf_pos: np.ndarray
    tf_quat_wxyz: np.ndarray
    wall_s: float
    observer: dict[str, np.ndarray] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def payload_kg(self) -> float:
        return self.scenario.payload_kg

    def mjcf_xml(self) -> str:
        """The MJCF of the simulated machine (recorded with the run), built on first use: it
        costs about a millisecond and only a recording needs it."""
        xml = self.extra.get("mjcf_xml")
        if xml is None:
            from skidsteer.machine.plant import plant_mjcf_xml

            xml = plant_mjcf_xml(self.payload_kg, self.params.simulation.timestep_s)
            self.extra["mjcf_xml"] = xml
        return xml

    def quadrant_switches(self) -> int:
        """Switches between quadrants III and IV while lowering (both sides lowering)."""
        q = self.boom["quadrant"]
        lowering = q >= 3
        return int(np.sum((q[1:] != q[:-1]) & lowering[1:] & lowering[:-1]))

    def speed_by_quadrant(self) -> dict[str, float | None]:
        """Mean lowering speed while in III and in IV, and their ratio (Eq. 1 ideal: 1/alpha;
        inside the limit cycle the speed lags the quadrant, so the ratio is not that)."""
        b = self.boom
        q, v = b["quadrant"], -b["v_mps"]
        lowering = b["disp_cmd_m3"] < 0.0
        out: dict[str, float | None] = {}
        for name, k in (("iii", 3), ("iv", 4)):
            sel = lowering & (q == k)
            out[f"speed_mean_{name}_mps"] = float(v[sel].mean()) if sel.any() else None
        iii, iv = out["speed_mean_iii_mps"], out["speed_mean_iv_mps"]
        out["speed_ratio_iii_iv"] = iii / iv if iii and iv else None
        return out

    def summary(self) -> dict[str, Any]:
        b = self.boom
        return {
            "scenario": self.scenario.name,
            "payload_kg": self.payload_kg,
            "seed": self.seed,
            "duration_s": float(self.scenario.duration_s),
            "steps": int(b["t_s"].size),
            "timestep_s": float(self.params.simulation.timestep_s),
            "wall_s": round(self.wall_s, 4),
            "real_time_factor": round(float(self.scenario.duration_s) / self.wall_s, 3)
            if self.wall_s > 0
            else None,
            "quadrant_switches": self.quadrant_switches(),
            "dp_min_pa": float(b["dp_pa"].min()),
            "dp_max_pa": float(b["dp_pa"].max()),
            "v_max_mps": float(np.abs(b["v_mps"]).max()),
            **self.speed_by_quadrant(),
            "controller": self.extra.get("controller", self.scenario.controller),
            # the circuit step's largest error, as a fraction of its tolerance (at most 1)
            "worst_step_error": round(float(self.extra.get("worst_step_error", 0.0)), 4),
            "energy_j": {k: round(v, 3) for k, v in self.extra.get("energy_j", {}).items()},
        }


_SCHEDULE: KinematicSchedule | None = None


def kinematic_schedule() -> KinematicSchedule:
    """The boom kinematics as numbers for the scheduled observer (empty and full machine).

    F_L and m_eq are affine in the payload mass (fixed payload position), so two machines give
    them exactly; tabulated over the cylinder extension, which the observer measures.
    """
    global _SCHEDULE
    if _SCHEDULE is None:
        empty, full = Machine(0.0), Machine(PAYLOAD_MAX_KG)
        lo, hi = empty.lift_range_rad()
        phis = np.linspace(lo, hi, 41)
        e = [empty.operating_point(p) for p in phis]
        f = [full.operating_point(p) for p in phis]
        x = np.array([o.extension_m for o in e])
        l0 = np.array([o.load_force_n for o in e])
        m0 = np.array([o.m_eq_kg for o in e])
        l1 = (np.array([o.load_force_n for o in f]) - l0) / PAYLOAD_MAX_KG
        m1 = (np.array([o.m_eq_kg for o in f]) - m0) / PAYLOAD_MAX_KG
        _SCHEDULE = KinematicSchedule(x, l0, l1, m0, m1, PAYLOAD_MAX_KG)
    return _SCHEDULE


def boom_signals(
    t_s: np.ndarray,
    states: np.ndarray,
    *,
    phi_rad: np.ndarray,
    x_m: np.ndarray,
    v_mps: np.ndarray,
    disp_cmd_m3: np.ndarray,
    operator_cmd: np.ndarray,
    load_force_n: np.ndarray,
    m_eq_kg: np.ndarray,
    params: HydraulicParams,
    frame: dict[str, np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The ``/boom/state`` columns (in ``BOOM_SIGNALS`` order) and the energy balance of a
    run, from its logged circuit states (T, N_STATES) and motion (T,): the derived signals
    are the same pure functions as the step, vectorised over the run. Many machines come at
    once, (M, T, N_STATES) and (M, T) (``t_s`` and ``operator_cmd`` stay (T,)): the same
    element-wise arithmetic, so the same bits per machine."""
    states = np.ascontiguousarray(states)
    out: dict[str, np.ndarray] = dict.fromkeys(BOOM_SIGNALS)  # the canonical column order
    out["t_s"] = t_s
    out["phi_rad"] = phi_rad
    out["x_m"] = x_m
    out["v_mps"] = v_mps
    for key, col in (("disp_m3", DISP), ("p_a_pa", P_A), ("p_b_pa", P_B), ("p_charge_pa", P_L)):
        out[key] = states[..., col].copy()
    out["disp_cmd_m3"] = disp_cmd_m3
    out["operator_cmd"] = operator_cmd
    out["load_force_n"] = load_force_n
    out["m_eq_kg"] = m_eq_kg
    state = np.stack(
        [
            out["disp_m3"],
            out["p_a_pa"],
            out["p_b_pa"],
            out["p_charge_pa"],
            states[..., S_A].copy(),
            states[..., S_B].copy(),
            states[..., R_A].copy(),
            states[..., R_B].copy(),
        ],
        axis=-1,
    )
    out["dp_pa"] = out["p_a_pa"] - out["p_b_pa"]
    out["quadrant"] = quadrant(out["disp_m3"], out["dp_pa"]).astype(float)
    out["friction_n"] = friction_force(out["v_mps"], out["p_a_pa"], out["p_b_pa"], params.friction)
    out["cylinder_force_n"] = cylinder_force(state, out["v_mps"], params, out["friction_n"])
    q = flows(state, params)
    out["charge_flow_m3_s"] = q.charge_line_out
    for key, value in (frame or {}).items():  # the frame on its tyres (frame_signals)
        out[key] = value
    energy = energy_balance(
        out["t_s"],
        state,
        out["v_mps"],
        out["load_force_n"],
        params,
        q,
        out["friction_n"],
        out["x_m"],
    )
    return out, energy


def check_plant_overrides(names: Iterable[str]) -> None:
    """Only hydraulics.* parameters belong to the machine (the rest is controller, observer,
    sensors, simulation)."""
    for name in names:
        if not name.startswith("hydraulics."):
            raise ValueError(
                f"plant override {name!r}: only hydraulics.* parameters belong to the plant"
            )


def plant_params(rp: RunParams, plant_overrides: dict[str, float] | None) -> HydraulicParams:
    """The machine's hydraulics: ``rp``'s, changed by ``plant_overrides`` (``hydraulics.*``
    names only; the observer and the controller keep ``rp``'s)."""
    check_plant_overrides(plant_overrides or {})
    if not plant_overrides:
        return rp.hydraulics
    return rp.with_overrides(dict(plant_overrides)).hydraulics


def run_params(
    sc: Scenario, overrides: dict[str, float] | None, params: RunParams | None = None
) -> tuple[RunParams, int]:
    """The run's parameters (defaults, then the scenario's overrides, then the caller's) and
    the plant steps per control sample; refuses a control period that is not a whole number
    of steps, or an observer that does not run with the controller."""
    rp = (params or RunParams()).with_overrides(dict(sc.overrides))
    rp = rp.with_overrides(overrides or {})
    dt = rp.simulation.timestep_s
    ctl_every = samples(rp.control.period_s, dt)
    if ctl_every < 1 or abs(ctl_every * dt - rp.control.period_s) > 1e-9:
        raise ValueError(
            f"control.period_s={rp.control.period_s!r} must be a whole multiple of "
            f"simulation.timestep_s={dt!r}"
        )
    if abs(rp.observer.sample_time_s - rp.control.period_s) > 1e-12:
        raise ValueError(
            f"observer.sample_time_s={rp.observer.sample_time_s!r} must equal control.period_s="
            f"{rp.control.period_s!r} (the observer runs with the controller)"
        )
    return rp, ctl_every


def stop_marks(
    n_steps: int, every: tuple[int, ...], ctl_every: int, external: bool
) -> Iterator[int]:
    """The steps at which the loop leaves MuJoCo, in order, and then the end: every ``every[j]``
    steps (the physics' checks, progress) and, for a controller of the interface, every
    control sample (its command comes from Python). Everything else happens inside
    ``mj_step`` (:mod:`skidsteer.run.control_callback`)."""
    marks = [range(0, n_steps, e) for e in every]
    if external:
        marks.append(range(0, n_steps, ctl_every))
    last = -1
    for k in heapq.merge(*marks, (n_steps,)):
        if k != last:
            yield k
            last = k


class BatchEndStopWarning(UserWarning):
    """Some machine of a batch reached an end stop: its run may differ from ``simulate()``.

    While machines sit on an end stop (an active tendon or joint limit) MuJoCo's constraint
    solve of the fleet can round differently from the single runs', and the stiff stop
    amplifies that: exact for the empty and rated machines of tests/test_batch.py, but a
    1200 kg machine pressed into both stops next to 300 and 1680 kg ones differs by up to 5 %
    of its dp range (and 2e-4 at 1680 kg). Of the built-in scenarios only ``top-stop-lower``
    reaches a stop (the top one): run it with ``simulate()`` where bits matter.
    """


def _checked_seeds(seeds: list[int]) -> list[int]:
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, numbers.Integral) or s < 0:
            raise ValueError(f"seed={s!r} must be a non-negative integer")
    return [int(s) for s in seeds]


def _controller(sc: Scenario, rp: RunParams) -> BaselineVelocityController:
    """The scenario's velocity controller, designed on the nominal model."""
    hp = rp.hydraulics
    if sc.controller == "predictive":
        return PredictiveVelocityController(hp, rp.control, rp.predictive)
    return BaselineVelocityController(hp, rp.control)


def _machine_probes(fleet: Fleet, i: int) -> list[tuple[np.ndarray, int]]:
    """What machine ``i``'s actuator logs each step beside its circuit state: the boom angle,
    the cylinder's length and velocity, its moment arm, the boom's centre of mass, the pivot
    (it moves with the frame: gravity's lever), the frame's heave and pitch and their rates,
    and its surge rate."""
    d = fleet.data
    com = d.subtree_com.reshape(-1)
    anchor = d.xanchor.reshape(-1)
    lift = int(fleet.lift_ids[0][i])
    c3 = 3 * int(fleet.boom_body[i])
    j3 = 3 * int(fleet.boom_joint[i])
    return [
        (d.qpos, int(fleet.boom_qpos[i])),
        (d.actuator_length, lift),
        (d.actuator_velocity, lift),
        (d.actuator_moment, int(fleet.moment_adr[i])),
        (com, c3),
        (com, c3 + 1),
        (com, c3 + 2),
        (anchor, j3),
        (anchor, j3 + 1),
        (anchor, j3 + 2),
        (d.qpos, int(fleet.heave_qpos[i])),
        (d.qpos, int(fleet.pitch_qpos[i])),
        (d.qvel, int(fleet.heave_dof[i])),
        (d.qvel, int(fleet.pitch_dof[i])),
        (d.qvel, int(fleet.surge_dof[i])),
    ]


def _machines_at_rest(
    fleet: Fleet,
    by_key: dict[tuple, HydraulicParams],
    plant_keys: list[tuple],
    phi0: float,
    native: bool,
) -> tuple[list[HydraulicActuator], list[list[tuple[np.ndarray, int]]], Any, np.ndarray]:
    """The machines posed at ``phi0``, each circuit holding its load (one vectorised solve per
    distinct plant): their actuators, probes, the compiled actuators' float slots (None in
    Python) and each boom's inertia J_D about its pivot."""
    m, d = fleet.model, fleet.data
    N = len(plant_keys)
    for plant_hp in by_key.values():
        if abs(fleet.stroke_m - plant_hp.cylinder.stroke_m) > 1e-3:
            raise ValueError(
                f"hydraulics.cylinder.stroke_m={plant_hp.cylinder.stroke_m!r} does not match "
                f"the model's tendon range {fleet.stroke_m:.4f} m (models/skidsteer.xml)"
            )
    int_slots = float_slots = None
    if native:
        from hydraulics import native as nat

        int_slots = np.zeros((N, nat.I_SIZE), dtype=np.int64)
        float_slots = np.zeros((N, nat.F_SIZE))
    fleet.pose(phi0)
    loads = fleet.load_force_n()
    j_d = np.array([fleet.j_d_kg_m2(i) for i in range(N)])
    holding = np.empty((N, N_STATES))
    for key, plant_hp in by_key.items():
        rows_of = [i for i in range(N) if plant_keys[i] == key]
        holding[rows_of] = holding_state(plant_hp, loads[rows_of])
    actuators: list[HydraulicActuator] = []
    for i in range(N):
        act = HydraulicActuator(
            m,
            d,
            by_key[plant_keys[i]],
            fleet.lift_names[i],
            fleet.retracted_length_m,
            native=native,
            slots=(int_slots[i], float_slots[i]) if native else None,
        )
        act.set_state(holding[i])
        actuators.append(act)
    return actuators, [_machine_probes(fleet, i) for i in range(N)], float_slots, j_d


def _derived_signals(
    fleet: Fleet,
    by_key: dict[tuple, HydraulicParams],
    plant_keys: list[tuple],
    logged: np.ndarray,
    o_cmd: np.ndarray,
    joystick: np.ndarray,
    j_d: np.ndarray,
    dt: float,
) -> tuple[list[dict[str, np.ndarray]], list[dict[str, float]]]:
    """Per machine, the derived boom signals and the energy balance from the logged states and
    pose, for all machines at once: one call per distinct plant (the derived signals take
    the parameters as scalars)."""
    N, n_steps = logged.shape[:2]
    pose = logged[:, :, N_STATES + 1 :]
    arms = pose[:, :, 2]
    torque = fleet.gravity_torque_nm(pose[:, :, 3:6], pose[:, :, 6:9])
    frames = fleet.frame_signals(*(pose[:, :, 9 + k] for k in range(4)))
    outs: list[dict[str, np.ndarray]] = [{} for _ in range(N)]
    energy_of: list[dict[str, float]] = [{} for _ in range(N)]
    for key, plant_hp in by_key.items():
        # all machines alike (the usual sweep): a view, not a gathered copy of the log
        rows_of: Any = (
            slice(None)
            if len(by_key) == 1
            else np.array([i for i in range(N) if plant_keys[i] == key])
        )
        columns, energies = boom_signals(
            np.arange(n_steps) * dt,
            logged[rows_of, :, :N_STATES],
            phi_rad=logged[rows_of, :, N_STATES],
            x_m=pose[rows_of, :, 0] - fleet.retracted_length_m,
            v_mps=pose[rows_of, :, 1],
            disp_cmd_m3=o_cmd[rows_of],
            operator_cmd=joystick if joystick.ndim == 1 else joystick[rows_of],
            load_force_n=torque[rows_of] / arms[rows_of],
            m_eq_kg=j_d[rows_of, None] / (arms[rows_of] * arms[rows_of]),
            params=plant_hp,
            frame={k: v[rows_of] for k, v in frames.items()},
        )
        for r, i in enumerate(range(N) if len(by_key) == 1 else rows_of.tolist()):
            # Machine i's row of each (M, T) column (a view: contiguous), the shared copied.
            outs[i] = {k: v[r] if v.ndim == 2 else v.copy() for k, v in columns.items()}
            energy_of[i] = {k: float(v[r]) for k, v in energies.items()}
            energy_of[i].update(
                fleet.frame_losses_j(np.arange(n_steps) * dt, pose[i, :, 9:], outs[i])
            )
    return outs, energy_of


def _observer_channel(
    ob: dict[str, np.ndarray], i: int, op: Any, sigma: tuple[float, float]
) -> dict[str, np.ndarray]:
    """Machine ``i``'s recorded observer columns, with its alarm: a causal filter of the
    measured dp and the prediction, run over the recorded samples (the same flags as sample
    by sample)."""
    o = {key: ob[key][:, i].copy() for key in OBSERVER_SIGNALS}
    o["horizon_s"][:] = op.horizon_s
    o["dp_pred_sigma_pa"] = np.where(o["dp_meas_pa"] >= 0.0, sigma[0], sigma[1])
    o["alarm"] = observer_alarm(op, o["dp_meas_pa"], o["dp_pred_pa"], sigma)
    for key in _OBSERVER_BOOLS:
        o[key] = o[key].astype(bool)
    return o


class _Clock(NamedTuple):
    """When each part of the loop runs, in plant steps of ``dt``."""

    n_steps: int
    dt: float
    ctl_every: int  # a control sample
    tf_every: int  # a /tf sample
    n_transport: int  # the D/A delay of a command


class _TfBuffers(NamedTuple):
    """The /tf channel being filled: times (T,), positions (T, N, B, 3), quaternions."""

    t: np.ndarray
    pos: np.ndarray
    quat: np.ndarray

    @classmethod
    def zeros(cls, n_tf: int, n_machines: int) -> _TfBuffers:
        shape = (n_tf, n_machines, len(TF_BODIES))
        return cls(np.zeros(n_tf), np.zeros((*shape, 3)), np.zeros((*shape, 4)))


class ExternalCommand(NamedTuple):
    """A command from outside the compiled sample: the inputs handed out, the set-up, the
    controller's name (for its errors) and V_max (the commands' limit)."""

    inputs: ControlInputs
    setup: ControllerSetup
    name: str
    vmax_m3: float


class SampleEvent(NamedTuple):
    """What the run loop yields at a control sample whose command comes from outside:
    the controller's inputs and set-up, and (for an environment's reward, never for a
    controller) the truth logged so far, (N, T, columns) filled up to step ``step``."""

    inputs: ControlInputs
    setup: ControllerSetup
    logged: np.ndarray
    step: int


def _external_sample(
    sample: ControlSample, ext: ExternalCommand, i: int, t_s: float, logged: np.ndarray, k: int
) -> Generator[SampleEvent, Any, None]:
    """Sample ``i``: up to the command, the command asked for (a yield), the rest."""
    io = sample.front(i, t_s)
    ext.inputs.t_s, ext.inputs.sample = t_s, i
    u = yield SampleEvent(ext.inputs, ext.setup, logged, k)
    io[:, -1] = checked_command(u, io.shape[0], ext.name, t_s, ext.vmax_m3)
    sample.back(i, t_s)


def drive(runs: Generator[SampleEvent, Any, list[Run]], controller: Any) -> list[Run]:
    """Run the loop ``runs`` (:func:`machine_runs`) to its end, ``controller`` (of the
    interface; None for a built-in) giving the commands; the loop is closed on any error,
    its callbacks uninstalled."""
    try:
        event = next(runs)
        if hasattr(controller, "start"):  # optional: a controller without state needs none
            _call(controller, "start", event.setup)
        while True:
            event = runs.send(_call(controller, "command_m3", event.inputs))
    except StopIteration as stop:
        return stop.value
    finally:
        runs.close()


def _call(controller: Any, method: str, arg: Any) -> Any:
    """``controller.method(arg)``; what it raises becomes one :class:`ControllerError` line
    naming the controller and the time (the original chained)."""
    try:
        return getattr(controller, method)(arg)
    except ControllerError:
        raise
    except Exception as exc:
        when = f" at t={arg.t_s:.3f} s" if isinstance(arg, ControlInputs) else ""
        raise ControllerError(
            f"controller {controller_name(controller)!r}{when}: {method} raised "
            f"{type(exc).__name__}: {exc}"
        ) from exc


def _step_fleet(
    fleet: Fleet,
    actuators: list[HydraulicActuator],
    probes: list[list[tuple[np.ndarray, int]]],
    sample: ControlSample,
    hand_on: bool,
    float_slots: np.ndarray | None,
    clock: _Clock,
    tf: _TfBuffers,
    name: str,
    progress: Callable[[float], None] | None,
    external: ExternalCommand | None = None,
) -> Generator[SampleEvent, Any, tuple[np.ndarray, list[int], float, bool, float]]:
    """Step the fleet through the run inside MuJoCo: the circuits in the actuator callbacks,
    the control samples, /tf and the commands' delay in the control callback
    (:mod:`skidsteer.run.control_callback`), one ``mj_step(nstep=...)`` per tenth of a
    simulated second (the physics' checks between: a failure is named within 0.1 s).
    With ``external`` each control sample yields its :class:`SampleEvent` between two
    ``mj_step`` calls and takes the commands sent back (a generator that never yields for the
    built-in controllers). ``hand_on``: the callback hands each command to the actuators
    ``clock.n_transport`` steps after its sample (into ``float_slots``, the compiled
    actuators' slots, or to the Python actuators where None); else the control sample writes
    the commands where the compiled actuators read them. Returns the logged states and probes (N, T,
    columns), the rows each actuator logged, the wall time in ``mj_step``, whether a limit
    constraint was active at some step, and the wall time."""
    m, d = fleet.model, fleet.data
    N, n_steps, dt, ctl_every = len(actuators), clock.n_steps, clock.dt, clock.ctl_every
    every = max(1, samples(1.0, dt) // ctl_every) * ctl_every  # progress: a second
    check_every = max(1, samples(0.1, dt) // ctl_every) * ctl_every
    marks = stop_marks(n_steps, (check_every, every), ctl_every, external is not None)
    native = actuators[0].native
    installed: list[HydraulicActuator] = []
    route = None
    guard = PhysicsGuard(name, dt)
    wall0 = time.perf_counter()
    try:
        guard.start()
        for act in actuators:
            installed.append(act.install())
        mujoco.mj_forward(m, d)  # the callbacks' first evaluation, as Plant.install
        guard.check(0.0)
        # (N, T, columns): machines lead, as boom_signals takes them; each logs its block.
        logged = np.empty((N, n_steps, N_STATES + len(probes[0])))
        for act, pr, block in zip(actuators, probes, logged):
            act.start_log(n_steps, pr, out=block)
        route, setter = _control_route(
            fleet, actuators, sample, clock, tf, hand_on, float_slots, external
        )
        control_callback.install(route, native, setter)
        sample.start()
        stepping = 0.0  # of the wall time, in mj_step (MuJoCo and the callbacks)
        for k, nxt in itertools.pairwise(marks):
            if external is not None and k % ctl_every == 0:
                yield from _external_sample(sample, external, k // ctl_every, k * dt, logged, k)
            if progress is not None and k % every == 0:
                progress(k / n_steps)
            t_step = time.perf_counter()
            mujoco.mj_step(m, d, nstep=nxt - k)
            stepping += time.perf_counter() - t_step
            guard.check(nxt * dt)
            # one call a step: an extra forward pass (mj_forward) would shift every event
            done = int(route.clock[control_callback.C_NEXT_STEP])
            if done != nxt:
                raise RuntimeError(f"the control callback ran {done} times in {nxt} steps")
        at_stop = bool(route.clock[control_callback.C_AT_STOP])
        rows = [act.stop_log() for act in actuators]
    finally:
        if route is not None:
            control_callback.uninstall(route)
        for act in installed:
            act.uninstall()
        guard.stop()
    return logged, rows, stepping, at_stop, time.perf_counter() - wall0


def _control_route(
    fleet: Fleet,
    actuators: list[HydraulicActuator],
    sample: ControlSample,
    clock: _Clock,
    tf: _TfBuffers,
    hand_on: bool,
    float_slots: np.ndarray | None,
    external: ExternalCommand | None,
) -> tuple[control_callback.Route, Callable[[], None] | None]:
    """The control callback's route of this fleet's run (its arrays, shared with the sample
    and the loop's buffers), and for the Python actuators what hands them the commands."""
    cc = control_callback
    d = fleet.data
    N = len(fleet.lift_names)
    c = np.zeros(cc.C_SIZE, dtype=np.int64)
    c[cc.C_N_STEPS], c[cc.C_CTL_EVERY] = clock.n_steps, clock.ctl_every
    c[cc.C_TF_EVERY], c[cc.C_N_TRANSPORT] = clock.tf_every, clock.n_transport
    c[cc.C_SAMPLE] = external is None
    commands, setter = np.zeros((N, 1)), None
    c[cc.C_HAND_ON] = hand_on
    if hand_on and float_slots is not None:  # into the compiled actuators' command slots
        from hydraulics import native as nat

        commands, c[cc.C_HAND_COL] = float_slots, nat.F_CMD
    elif hand_on:  # to the Python actuators, after each step's events

        def setter() -> None:
            for act, u in zip(actuators, commands[:, 0].tolist()):
                act.disp_cmd_m3 = u

    length = sample.plant[2]
    length[:] = d.actuator_length  # the lengths a sample at t = 0 reads
    arrays = dict(zip(SAMPLE_ARGUMENTS, sample.arguments))
    predictive, cmd_col = arrays.pop("predictive"), arrays.pop("cmd_col")
    retracted = arrays.pop("retracted")
    arrays.update(
        clock=c,
        floats=np.array([clock.dt, retracted]),
        length_now=d.actuator_length,
        xpos=d.xpos,
        xquat=d.xquat,
        tf_body=np.ascontiguousarray(fleet.tf_body, dtype=np.int64),
        tf_t=tf.t,
        tf_pos=tf.pos,
        tf_quat=tf.quat,
        hand_on=commands,
    )
    return cc.Route(d, arrays, predictive, cmd_col), setter


def simulate_machines(
    scenarios: list[Scenario],
    payloads: list[float],
    overrides: dict[str, float] | None,
    seeds: list[int],
    params: RunParams | None,
    plants: list[dict[str, float]],
    progress: Callable[[float], None] | None = None,
) -> list[Run]:
    """The run loop: one run per machine, machine i carrying ``payloads[i]``, ``seeds[i]``
    (its sensor noise) and ``plants[i]`` (its ``hydraulics.*`` overrides) and following
    ``scenarios[i]``'s joystick. The scenarios share duration, start, controller and overrides
    (one clock, one observer design); see :func:`skidsteer.run.batch.simulate_batch` for the
    argument checks of the public entry. ``progress`` is called with the fraction done about
    once per simulated second. A controller of the interface (``scenario.controller`` not a
    built-in) is resolved here, one fresh object for these machines, and called at each
    sample (:func:`drive`)."""
    user = resolve_controller(scenarios[0].controller)
    runs = machine_runs(scenarios, payloads, overrides, seeds, params, plants, progress, user)
    return drive(runs, user)


def machine_runs(
    scenarios: list[Scenario],
    payloads: list[float],
    overrides: dict[str, float] | None,
    seeds: list[int],
    params: RunParams | None,
    plants: list[dict[str, float]],
    progress: Callable[[float], None] | None = None,
    user: Any = None,
) -> Generator[SampleEvent, Any, list[Run]]:
    """:func:`simulate_machines` as a generator: with ``user`` (a controller of the
    interface, or anything standing for one: its ``name`` and ``plan`` are read) every
    control sample yields a :class:`SampleEvent` and takes the commands (N,) sent back;
    returns the runs. Without, it never yields. An environment steps this."""
    # -- the set-up, once ----------------------------------------------------------------------
    sc0 = scenarios[0]
    seeds = _checked_seeds(seeds)
    rp, ctl_every = run_params(sc0, overrides, params)
    hp = rp.hydraulics  # what the observers and the controllers are designed with
    # The machines' hydraulics, one parameter object per distinct set of overrides.
    plant_keys = [tuple(sorted(po.items())) for po in plants]
    by_key = {key: plant_params(rp, dict(key)) for key in dict.fromkeys(plant_keys)}
    dt = rp.simulation.timestep_s
    N = len(payloads)
    controller = _controller(sc0, rp) if user is None else plan_controller(user, rp)
    n_steps = int(math.floor(sc0.duration_s / dt + 0.5))
    t_steps = np.arange(n_steps) * dt
    joysticks = [sc.joystick(t_steps) for sc in scenarios]
    shared_joystick = all(np.array_equal(j, joysticks[0]) for j in joysticks[1:])
    joystick = joysticks[0] if shared_joystick else np.stack(joysticks)  # (T,) or (N, T)
    op = rp.observer
    template = PredictiveObserver(hp, op, kinematic_schedule() if op.scheduled else None)
    n_obs = (n_steps + ctl_every - 1) // ctl_every
    ob_rows = np.zeros((len(OBSERVER_SIGNALS), n_obs, N))  # the observer channel, recorded
    ob = dict(zip(OBSERVER_SIGNALS, ob_rows))
    tf_every = max(1, samples(1.0 / rp.simulation.tf_rate_hz, dt))
    tf = _TfBuffers.zeros((n_steps + tf_every - 1) // tf_every, N)

    # -- the machines, at rest at phi0 with the circuit holding the load ------------------------
    fleet = Fleet(payloads, dt)
    d = fleet.data
    lo, hi = fleet.lift_range_rad
    end_margin_rad = 0.02  # start clear of the end stops
    phi0 = lo + end_margin_rad + sc0.start_fraction * (hi - lo - 2 * end_margin_rad)
    native = rp.simulation.native
    retracted = fleet.retracted_length_m
    actuators, probes, float_slots, j_d = _machines_at_rest(fleet, by_key, plant_keys, phi0, native)
    d.time = 0.0
    n_transport = samples(rp.control.transport_delay_s, dt)  # D/A delay in plant steps
    # Without a transport delay the sample writes the commands where the compiled actuators
    # read them; otherwise the control callback hands each on n_transport steps later.
    direct = native and n_transport == 0
    if native:
        from hydraulics import native as nat
    sample = ControlSample(
        controller,
        BatchedObserver(template, N),
        SensorArray(rp.sensors, seeds, n_obs),
        joystick[..., ::ctl_every],
        samples(rp.control.reference_delay_s, rp.control.period_s),
        ob_rows,
        # the lengths of the step before, as the control callback keeps them
        plant=(d.act, fleet.act_index, d.actuator_length.copy(), fleet.lift_ids[0], retracted),
        command_out=(float_slots, nat.F_CMD) if direct else None,
        external=user is not None,
    )
    issued = ob["disp_applied_m3"]  # (n_obs, N): the command of each sample
    external = None
    if user is not None:
        name = controller_name(user)
        inputs = ControlInputs(sample.io)
        vmax = hp.pump.displacement_max_m3
        external = ExternalCommand(inputs, setup_for(controller, sample, rp), name, vmax)

    clock = _Clock(n_steps, dt, ctl_every, tf_every, n_transport)
    with stage_timers(rp.simulation.stage_timers):
        logged, rows, stepping, at_stop, wall = yield from _step_fleet(
            fleet,
            actuators,
            probes,
            sample,
            not direct,
            float_slots,
            clock,
            tf,
            sc0.name,
            progress,
            external,
        )
    if any(r != n_steps for r in rows):
        raise RuntimeError(f"the actuators logged {min(rows)} of {n_steps} steps")
    check_step_tolerance(sc0.name, payloads, actuators, by_key[plant_keys[0]].step, dt)
    if at_stop and N > 1:
        warnings.warn(
            f"{sc0.name}: a machine of this batch reached an end stop; there the fleet's "
            "constraint solve can differ from simulate() (see BatchEndStopWarning)",
            BatchEndStopWarning,
            stacklevel=3,
        )

    # -- per run: the derived signals, the observer's alarm, the run -----------------------------
    # V_d as issued at each step: the sample's command, held until the next
    o_cmd = np.repeat(issued.T, ctl_every, axis=1)[:, :n_steps]
    outs, energy_of = _derived_signals(fleet, by_key, plant_keys, logged, o_cmd, joystick, j_d, dt)
    name = controller.name if user is None else controller_name(user)
    rest = (template, scenarios, payloads, seeds, plants, plant_keys, tf, logged, wall, stepping)
    step_errors = [a.worst_step_error for a in actuators]
    return _assemble_runs(rp, ob, outs, energy_of, name, *rest, step_errors)


def _assemble_runs(
    rp: RunParams,
    ob: dict[str, np.ndarray],
    outs: list[dict[str, np.ndarray]],
    energy_of: list[dict[str, float]],
    controller_name: str,
    template: PredictiveObserver,
    scenarios: list[Scenario],
    payloads: list[float],
    seeds: list[int],
    plants: list[dict[str, float]],
    plant_keys: list[tuple],
    tf: _TfBuffers,
    logged: np.ndarray,
    wall: float,
    stepping: float,
    step_errors: list[float],
) -> list[Run]:
    """The runs of the machines, each with its observer channel and alarm, checked finite."""
    N, op = len(payloads), rp.observer
    sp = rp.sensors
    sigma = observer_prediction_sigma_pa(
        template,
        measurement_noise_std(
            sp.pressure_noise_pa, sp.displacement_noise_m3, sp.pressure_quantum_pa
        ),
    )
    runs = []
    for i in range(N):
        sc = with_payload(scenarios[i], payloads[i])
        o = _observer_channel(ob, i, op, sigma)
        check_finite(f"{sc.name} at {payloads[i]:g} kg", {"boom": outs[i], "observer": o})
        run = Run(
            sc,
            rp,
            seeds[i],
            outs[i],
            tf.t.copy(),
            TF_BODIES,
            np.ascontiguousarray(tf.pos[:, i]),
            np.ascontiguousarray(tf.quat[:, i]),
            wall / N,
            observer=o,
        )
        run.extra["controller"] = controller_name
        run.extra["energy_j"] = energy_of[i]
        run.extra["stepping_s"] = stepping / N  # this run's share, as wall_s
        run.extra["worst_step_error"] = step_errors[i]
        run.extra["circuit_state"] = logged[i, :, :N_STATES].copy()
        if plants[i]:
            run.extra["plant_overrides"] = dict(plant_keys[i])
        runs.append(run)
    return runs


def simulate(
    scenario: Scenario | str,
    payload_kg: float | None = None,
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    params: RunParams | None = None,
    controller: str | Any = None,
    plant_overrides: dict[str, float] | None = None,
    progress: Callable[[float], None] | None = None,
) -> Run:
    """Run ``scenario`` headless and return its signals.

    ``payload_kg`` replaces the scenario's payload; ``overrides`` (dotted names, see
    ``skidsteer params``) are applied after the scenario's own; ``seed`` feeds the sensor noise.
    ``plant_overrides`` (``hydraulics.*`` names) change the machine only: the observer and the
    controller keep the parameters above, as a real controller keeps its nominal model
    (robustness studies). ``run.params`` are those nominal ones; the recording names both.
    ``progress`` is called with the fraction done about once per simulated second.
    ``controller`` replaces the scenario's: "baseline", "predictive", ``module:Name`` or an
    object of the controller interface (:mod:`skidsteer.run.controller`, copied for the run).
    """
    sc = resolve(scenario) if isinstance(scenario, str) else scenario
    if payload_kg is not None:
        sc = with_payload(sc, payload_kg)
    if controller is not None:
        sc = dataclasses.replace(sc, controller=controller)
    plants = [dict(plant_overrides or {})]
    return simulate_machines([sc], [sc.payload_kg], overrides, [seed], params, plants, progress)[0]
