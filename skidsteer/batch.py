"""Many runs at once: :func:`simulate` for a list of payloads (and seeds) in one MuJoCo model.

The machines are copies of the Plant's loader, hydraulic actuators included, in one
``MjModel`` (non-interacting: the loader has no contacts), each with its own circuit: one
:class:`hydraulics.actuator.HydraulicActuator` per machine, all served by the compiled
callback (:mod:`hydraulics.native` routes each actuator id to its machine's slot). So one
``mj_step(nstep=...)`` advances every machine between two events, and the Python left per
control sample is vectorised over machines. The arithmetic is the single run's:

* the circuit step is the one the single run's callback computes (same kernel, same bits;
  ``simulation.native=0`` runs the Python callbacks instead, the same bits again);
* each machine's rows of the combined model are computed by the same code as its own model
  (tree-local dynamics), so the runs come out bit-identical to :func:`simulate`;
* the observers are :class:`observer.batched.BatchedObserver` (the streaming observer's
  kernels compiled, one loop over machines: same bits); sensors, controllers and
  delay lines are the single run's objects (one per machine where they hold state or noise).

One caveat: while machines sit on an end stop (an active tendon or joint limit) MuJoCo's
constraint solve of the fleet can round differently from the single runs', and the stiff
stop amplifies that: exact for the empty and rated machines of tests/test_batch.py, but a
1200 kg machine pressed into both stops next to 300 and 1680 kg ones differs by up to 5 % of
its dp range (and 2e-4 at 1680 kg). The built-in scenarios never reach the stops; a batch
that does warns (``BatchEndStopWarning``): compare such runs against ``simulate()``.

:func:`simulate_batch` runs parts of the fleet side by side on threads (the stepping and the
compiled observer release the GIL), or, with ``executor``, spreads chunks of payloads over
processes (or a Dask cluster).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import math
import numbers
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from hydraulics.actuator import HydraulicActuator, hydraulic_actuator_spec
from hydraulics.circuit import (
    DISP,
    N_STATES,
    P_A,
    P_B,
)
from observer.batched import BatchedObserver
from observer.predictive import PredictiveObserver
from skidsteer.control import (
    BaselineVelocityController,
    DelayLine,
    PredictiveVelocityController,
    samples,
)
from skidsteer.machine import (
    BOOM_JOINT,
    LIFT_TENDONS,
    TILT_ACTUATOR,
    TILT_JOINT,
    Machine,
    compile_spec,
    payload_inertial,
    payload_spec,
    rest_pose,
    set_payload,
    validate_payload_kg,
)
from skidsteer.params import RunParams
from skidsteer.plant import holding_state
from skidsteer.scenarios import Scenario, resolve, with_payload
from skidsteer.sensors import Sensors
from skidsteer.simulation import (
    OBSERVER_SIGNALS,
    TF_BODIES,
    Run,
    boom_signals,
    kinematic_schedule,
    next_event,
    plant_params,
    run_params,
)

__all__ = [
    "BatchEndStopWarning",
    "Fleet",
    "default_threads",
    "run_and_score",
    "simulate_batch",
    "sweep",
]


def _ancestor(m: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(m.body_parentid[body])
    return False


def _copy_option(dst: Any, src: Any) -> None:
    for name in dir(src):
        if name.startswith("_"):
            continue
        value = getattr(src, name)
        if callable(value):
            continue
        try:
            if isinstance(value, np.ndarray):
                getattr(dst, name)[...] = value
            else:
                setattr(dst, name, value)
        except (AttributeError, TypeError):
            pass


def compile_fleet(payloads_kg: Sequence[float], timestep_s: float) -> mujoco.MjModel:
    """N copies of the Plant's loader (prefix ``m<i>/``) in one model, compiled from specs."""
    single = payload_spec(0.0)
    single.option.timestep = timestep_s
    parent = mujoco.MjSpec()
    _copy_option(parent.option, single.option)
    # One parse for all: the geoms are all visual (no contacts, explicit inertials), so they
    # leave the dynamics alone and only cost kinematics; then a copy per payload.
    base = payload_spec(0.0)
    base.option.timestep = timestep_s
    hydraulic_actuator_spec(base, LIFT_TENDONS)  # the Plant's actuators, one circuit each
    for geom in list(base.geoms):
        base.delete(geom)
    for i, p in enumerate(payloads_kg):
        child = base.copy()
        set_payload(child, validate_payload_kg(p))
        parent.worldbody.add_frame().attach_body(child.body("frame"), f"m{i}/", "")
    model = compile_spec(parent)
    _copy_option(model.opt, compile_spec(single).opt)
    return model


@dataclass(frozen=True)
class _FleetTemplate:
    model: mujoco.MjModel  # compiled with empty payloads; copied, never stepped
    payload_body: np.ndarray  # body id of each machine's payload
    lift_range_rad: tuple[float, float]
    retracted_length_m: float
    stroke_m: float
    tilt_kp: float
    subtree_size: int  # bodies of one machine's boom subtree (boom, bucket, payload)


@functools.lru_cache(maxsize=8)
def _fleet_template(n_machines: int, timestep_s: float) -> _FleetTemplate:
    """Compiling N machines costs about a millisecond each; the payloads change only the
    payload bodies' masses and inertias, so a fleet is a copy of this with those set."""
    model = compile_fleet([0.0] * n_machines, timestep_s)
    spec = payload_spec(0.0)
    spec.option.timestep = timestep_s
    hydraulic_actuator_spec(spec, LIFT_TENDONS)
    mach = Machine(0.0, model=compile_spec(spec))  # the payload-free facts of one machine
    sm = mach.model
    boom = int(sm.body("boom").id)
    return _FleetTemplate(
        model=model,
        payload_body=np.array([model.body(f"m{i}/payload").id for i in range(n_machines)]),
        lift_range_rad=mach.lift_range_rad(),
        retracted_length_m=mach.retracted_length_m,
        stroke_m=mach.stroke_m,
        tilt_kp=mach.tilt_kp,
        subtree_size=sum(1 for b in range(sm.nbody) if _ancestor(sm, b, boom)),
    )


class Fleet:
    """N loaders in one MjModel (prefix ``m<i>/``), each with the Plant's hydraulic actuators.

    The model is a copy of a cached compiled fleet with the payload bodies' masses and
    inertias set and MuJoCo's derived constants recomputed (``mj_setConst``, and the two mass
    statistics of ``model.stat``): the same model, array for array and statistic for
    statistic, as compiling the fleet with those payloads (:func:`compile_fleet`).
    """

    def __init__(self, payloads_kg: Sequence[float], timestep_s: float) -> None:
        self.payloads_kg = [validate_payload_kg(p) for p in payloads_kg]
        n = len(self.payloads_kg)
        tpl = _fleet_template(n, float(timestep_s))
        self.model = m = copy.copy(tpl.model)
        for body, p in zip(tpl.payload_body, self.payloads_kg):
            m.body_mass[body], m.body_inertia[body] = payload_inertial(p)
        self.data = mujoco.MjData(m)
        mujoco.mj_setConst(m, self.data)
        # The compiler's statistics of the masses (mj_setConst leaves them): mean body mass and
        # mean diagonal inertia at qpos0, summed in order as the compiler sums them.
        mass = 0.0
        for value in m.body_mass[1:].tolist():
            mass += value
        m.stat.meanmass = mass / (m.nbody - 1)
        inertia = 0.0
        for value in m.dof_M0.tolist():
            inertia += value
        m.stat.meaninertia = inertia / m.nv
        self.lift_range_rad = tpl.lift_range_rad
        self.retracted_length_m = tpl.retracted_length_m
        self.stroke_m = tpl.stroke_m
        self.tilt_kp = tpl.tilt_kp
        self.subtree_size = tpl.subtree_size

        def ids(fn, name: str) -> np.ndarray:
            return np.array([fn(f"m{i}/{name}") for i in range(n)], dtype=np.intp)

        self.lift_names = [[f"m{i}/{t}" for t in LIFT_TENDONS] for i in range(n)]
        self.lift_ids = [ids(lambda s: m.actuator(s).id, t) for t in LIFT_TENDONS]
        self.tilt_act = ids(lambda s: m.actuator(s).id, TILT_ACTUATOR)
        self.boom_joint = ids(lambda s: m.joint(s).id, BOOM_JOINT)
        self.boom_qpos = ids(lambda s: m.joint(s).qposadr[0], BOOM_JOINT)
        self.boom_dof = ids(lambda s: m.joint(s).dofadr[0], BOOM_JOINT)
        self.tilt_qpos = ids(lambda s: m.joint(s).qposadr[0], TILT_JOINT)
        self.tilt_dof = ids(lambda s: m.joint(s).dofadr[0], TILT_JOINT)
        self.boom_body = ids(lambda s: m.body(s).id, "boom")
        self.tf_body = np.stack([ids(lambda s: m.body(s).id, b) for b in TF_BODIES], axis=1)
        # act of machine i's circuit: act[act_index[:, i]] (state j in row j)
        self.act_index = m.actuator_actadr[self.lift_ids[0]][None, :] + np.arange(N_STATES)[:, None]

    def pose(self, phi_rad: float) -> None:
        """Machine.pose for every machine: boom at ``phi_rad``, bucket held, at rest."""
        m, d = self.model, self.data
        rest_pose(
            m,
            d,
            phi_rad,
            self.boom_qpos,
            self.tilt_qpos,
            self.tilt_dof,
            self.tilt_act,
            self.tilt_kp,
        )
        # The sparse layout of actuator_moment exists once the transmission was computed.
        self.moment_adr = d.moment_rowadr[self.lift_ids[0]].copy()
        cols = d.moment_colind[self.moment_adr]
        if not np.array_equal(cols, self.boom_dof) or np.any(
            d.moment_rownnz[self.lift_ids[0]] != 1
        ):
            raise AssertionError("the lift actuator's moment row must be the boom DOF alone")

    def load_force_n(self) -> np.ndarray:
        """Machine.load_force_n of every machine (gravity on the boom over the moment arm)."""
        d = self.data
        return d.qfrc_bias[self.boom_dof] / d.actuator_moment[self.moment_adr]

    def j_d_kg_m2(self, i: int) -> float:
        """Machine.j_d_kg_m2 of machine ``i``, the same arithmetic on its rows."""
        m, d = self.model, self.data
        joint = int(self.boom_joint[i])
        axis = d.xaxis[joint]
        anchor = d.xanchor[joint]
        total = 0.0
        first = int(self.boom_body[i])
        for body in range(first, first + self.subtree_size):
            r = d.xipos[body] - anchor
            r_perp = r - axis * float(axis @ r)
            rot = d.ximat[body].reshape(3, 3)
            inertia_world = rot @ np.diag(m.body_inertia[body]) @ rot.T
            total += m.body_mass[body] * float(r_perp @ r_perp) + float(axis @ inertia_world @ axis)
        return total

    def gravity_torque_nm(self, subtree_com: np.ndarray) -> np.ndarray:
        """Torques of gravity about each boom pivot, from logged subtree centres (N, T, 3)."""
        m, d = self.model, self.data
        out = np.empty(subtree_com.shape[:2])
        for i in range(subtree_com.shape[0]):
            joint = int(self.boom_joint[i])
            weight = m.body_subtreemass[self.boom_body[i]] * m.opt.gravity
            lever = subtree_com[i] - d.xanchor[joint]
            out[i] = -(np.cross(lever, weight) @ d.xaxis[joint])
        return out


# One dict of hydraulics.* overrides for every machine, or one per machine.
PlantOverrides = Mapping[str, float] | Sequence[Mapping[str, float] | None] | None


def _per_machine_plants(plant_overrides: PlantOverrides, n: int) -> list[dict[str, float]]:
    if plant_overrides is None or isinstance(plant_overrides, Mapping):
        return [dict(plant_overrides or {})] * n
    plants = [dict(po or {}) for po in plant_overrides]
    if len(plants) != n:
        raise ValueError(f"got {len(plants)} plant_overrides for {n} payloads")
    return plants


def _per_machine_scenarios(
    scenario: Scenario | str | Sequence[Scenario | str], n: int, controller: str | None
) -> list[Scenario]:
    """One Scenario per machine (``controller`` replacing theirs); a batch shares the
    duration, the start, the controller and the overrides (one observer design, one clock)."""
    if isinstance(scenario, str | Scenario):
        one = resolve(scenario) if isinstance(scenario, str) else scenario
        scenarios = [one] * n
    else:
        scenarios = [resolve(s) if isinstance(s, str) else s for s in scenario]
        if len(scenarios) != n:
            raise ValueError(f"got {len(scenarios)} scenarios for {n} payloads")
    if controller is not None:
        scenarios = [dataclasses.replace(s, controller=controller) for s in scenarios]
    first = scenarios[0]
    for s in scenarios[1:]:
        for name in ("duration_s", "start_fraction", "controller", "overrides"):
            if getattr(s, name) != getattr(first, name):
                raise ValueError(
                    f"scenario {s.name!r}: {name}={getattr(s, name)!r} differs from "
                    f"{first.name!r}'s {getattr(first, name)!r}; the scenarios of a batch "
                    "share duration_s, start_fraction, controller and overrides"
                )
    return scenarios


class BatchEndStopWarning(UserWarning):
    """Some machine of a batch reached an end stop: its run may differ from ``simulate()``."""


MIN_MACHINES_PER_THREAD = 16  # below this the Python per sample outweighs what a thread gains


def default_threads(n_machines: int) -> int:
    """Threads :func:`simulate_batch` uses for ``n_machines``: one per CPU, each with at least
    ``MIN_MACHINES_PER_THREAD`` machines."""
    return max(1, min(os.cpu_count() or 1, n_machines // MIN_MACHINES_PER_THREAD))


def _split(n: int, parts: int) -> list[range]:
    parts = max(1, min(parts, n))
    edges = [round(i * n / parts) for i in range(parts + 1)]
    return [range(a, b) for a, b in zip(edges, edges[1:]) if b > a]


def simulate_batch(
    scenario: Scenario | str | Sequence[Scenario | str],
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int | Sequence[int] = 0,
    params: RunParams | None = None,
    controller: str | None = None,
    *,
    executor: Executor | None = None,
    chunks: int | None = None,
    plant_overrides: PlantOverrides = None,
    threads: int | None = None,
) -> list[Run]:
    """:func:`~skidsteer.simulation.simulate` of ``scenario`` at every payload, all at once.

    Returns one :class:`~skidsteer.simulation.Run` per payload, in order, equal to what
    ``simulate(scenario, payload_kg=p, overrides=..., seed=s, params=..., controller=...,
    plant_overrides=...)`` returns (see the module docstring); ``seed`` is one seed for all or
    one per payload, ``plant_overrides`` (``hydraulics.*``: the machine, not the observer or
    the controller) one dict for all or one per payload (Monte-Carlo over the plant);
    ``scenario`` one for all or one per payload (commands: each machine its own joystick
    profile; they must share duration, start, controller and overrides).
    ``wall_s`` of each run is its share of the batch loop. With ``executor`` the payloads are
    cut into ``chunks`` (default 2) contiguous batches, each run in one task (results in
    order). Without one, the machines are cut into ``threads`` fleets run side by side on
    threads (MuJoCo and the compiled callbacks and observer loops release the GIL; default:
    one per CPU, at least 16 machines each, see :func:`default_threads`; one with
    ``simulation.native=0``, whose Python callbacks stop MuJoCo compiling models on other
    threads). The results do not depend on either.
    """
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
    ):
        raise ValueError(f"threads={threads!r} must be a positive integer")
    payloads = [float(p) for p in payloads_kg]
    if not payloads:
        return []
    seeds = [seed] * len(payloads) if isinstance(seed, numbers.Integral) else list(seed)
    if len(seeds) != len(payloads):
        raise ValueError(f"got {len(seeds)} seeds for {len(payloads)} payloads")
    plants = _per_machine_plants(plant_overrides, len(payloads))
    scenarios = _per_machine_scenarios(scenario, len(payloads), controller)
    rp, _ = run_params(scenarios[0], overrides, params)
    if rp.simulation.native < 0.5:
        # MuJoCo refuses to compile while Python act callbacks run: one thread at a time.
        if threads is not None and threads > 1:
            raise ValueError(
                f"threads={threads!r} needs the compiled callbacks (simulation.native=1); "
                "with simulation.native=0 the batch runs on one thread"
            )
        threads = 1
    n_threads = default_threads(len(payloads)) if threads is None else threads
    if executor is None and n_threads == 1:
        return _simulate_batch(scenarios, payloads, overrides, seeds, params, plants)
    with contextlib.ExitStack() as stack:
        if executor is None:  # parts of the fleet side by side on threads
            executor = stack.enter_context(ThreadPoolExecutor(n_threads))
            chunks = n_threads
        futures = [
            executor.submit(
                simulate_batch,
                [scenarios[i] for i in part],
                [payloads[i] for i in part],
                overrides,
                [seeds[i] for i in part],
                params,
                plant_overrides=[plants[i] for i in part],
                threads=1,
            )
            for part in _split(len(payloads), chunks or 2)
        ]
        return [run for f in futures for run in f.result()]


def _simulate_batch(
    scenarios: list[Scenario],
    payloads: list[float],
    overrides: dict[str, float] | None,
    seeds: list[int],
    params: RunParams | None,
    plants: list[dict[str, float]],
) -> list[Run]:
    # -- the set-up of simulate(), once ---------------------------------------------------------
    sc0 = scenarios[0]
    scs = [with_payload(sc, p) for sc, p in zip(scenarios, payloads)]
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, numbers.Integral) or s < 0:
            raise ValueError(f"seed={s!r} must be a non-negative integer")
    seeds = [int(s) for s in seeds]
    rp, ctl_every = run_params(sc0, overrides, params)
    hp = rp.hydraulics  # what the observers and the controllers are designed with
    # The machines' hydraulics, one parameter object per distinct set of overrides.
    plant_keys = [tuple(sorted(po.items())) for po in plants]
    by_key = {key: plant_params(rp, dict(key)) for key in dict.fromkeys(plant_keys)}
    plant_hps = [by_key[key] for key in plant_keys]
    dt = rp.simulation.timestep_s
    N = len(payloads)
    sensors = [Sensors(rp.sensors, np.random.default_rng(s)) for s in seeds]
    predictive = sc0.controller == "predictive"

    def make_controller():
        if predictive:
            return PredictiveVelocityController(hp, rp.control, rp.predictive)
        return BaselineVelocityController(hp, rp.control)

    sp = rp.sensors
    noisy_measure = bool(
        sp.pressure_noise_pa
        or sp.displacement_noise_m3
        or sp.position_noise_m
        or sp.pressure_quantum_pa
    )
    n_steps = int(math.floor(sc0.duration_s / dt + 0.5))
    t_steps = np.arange(n_steps) * dt
    joysticks = [sc.joystick(t_steps) for sc in scenarios]
    shared_joystick = all(np.array_equal(j, joysticks[0]) for j in joysticks[1:])
    joystick = joysticks[0] if shared_joystick else np.stack(joysticks)  # (T,) or (N, T)
    # One controller and one reference line for all unless they hold per-machine state.
    # (different commands alone need none: the baseline plans arrays of commands)
    per_machine = predictive or bool(sp.command_noise)
    controllers = [make_controller() for _ in range(N if per_machine else 1)]
    n_ref = samples(rp.control.reference_delay_s, rp.control.period_s)
    references = [DelayLine(n_ref) for _ in controllers]

    op = rp.observer
    template = PredictiveObserver(hp, op, kinematic_schedule() if op.scheduled >= 0.5 else None)
    obs = BatchedObserver(template, N)
    n_h = template.n

    n_obs = (n_steps + ctl_every - 1) // ctl_every
    ob = {k: np.zeros((n_obs, N)) for k in OBSERVER_SIGNALS}
    tf_every = max(1, samples(1.0 / rp.simulation.tf_rate_hz, dt))
    n_tf = (n_steps + tf_every - 1) // tf_every
    tf_t = np.zeros(n_tf)
    tf_pos = np.zeros((n_tf, N, len(TF_BODIES), 3))
    tf_quat = np.zeros((n_tf, N, len(TF_BODIES), 4))

    # -- the machines (Plant + plant.rest(phi0) of simulate, for all) ---------------------------
    fleet = Fleet(payloads, dt)
    m, d = fleet.model, fleet.data
    for plant_hp in by_key.values():
        if abs(fleet.stroke_m - plant_hp.cylinder.stroke_m) > 1e-3:
            raise ValueError(
                f"hydraulics.cylinder.stroke_m={plant_hp.cylinder.stroke_m!r} does not match "
                f"the model's tendon range {fleet.stroke_m:.4f} m (models/skidsteer.xml)"
            )
    lo, hi = fleet.lift_range_rad
    end_margin_rad = 0.02  # start clear of the end stops
    phi0 = lo + end_margin_rad + sc0.start_fraction * (hi - lo - 2 * end_margin_rad)
    native = rp.simulation.native >= 0.5
    retracted = fleet.retracted_length_m
    if native:
        from hydraulics import native as nat

        int_slots = np.zeros((N, nat.I_SIZE), dtype=np.int64)
        float_slots = np.zeros((N, nat.F_SIZE))
    actuators: list[HydraulicActuator] = []
    probes: list[list[tuple[np.ndarray, int]]] = []
    fleet.pose(phi0)
    loads = fleet.load_force_n()
    j_d = np.array([fleet.j_d_kg_m2(i) for i in range(N)])
    com = d.subtree_com.reshape(-1)
    for i in range(N):
        plant_hp = plant_hps[i]
        act = HydraulicActuator(
            m,
            d,
            plant_hp,
            fleet.lift_names[i],
            retracted,
            native=native,
            slots=(int_slots[i], float_slots[i]) if native else None,
        )
        act.set_state(holding_state(plant_hp, float(loads[i])))
        actuators.append(act)
        lift = int(fleet.lift_ids[0][i])
        c3 = 3 * int(fleet.boom_body[i])
        # What simulate() logs each step (its probes), for this machine's rows.
        probes.append(
            [
                (d.qpos, int(fleet.boom_qpos[i])),
                (d.actuator_length, lift),
                (d.actuator_velocity, lift),
                (d.actuator_moment, int(fleet.moment_adr[i])),
                (com, c3),
                (com, c3 + 1),
                (com, c3 + 2),
            ]
        )
    d.time = 0.0
    o_cmd = np.zeros((N, n_steps))  # V_d per machine and step (held between control samples)
    margin, arm = op.alarm_margin_pa, op.alarm_arm_pa
    n_transport = samples(rp.control.transport_delay_s, dt)  # D/A delay in plant steps
    disp_cmd: Any = np.zeros(N)
    u_prev: Any = 0.0

    act_index, lift0 = fleet.act_index, fleet.lift_ids[0]
    installed: list[HydraulicActuator] = []
    wall0 = time.perf_counter()
    try:
        for act in actuators:
            installed.append(act.install())
        mujoco.mj_forward(m, d)  # Plant.install
        # (N, T, columns): machines lead, as boom_signals takes them; each logs its block.
        logged = np.empty((N, n_steps, N_STATES + len(probes[0])))
        for act, pr, block in zip(actuators, probes, logged):
            act.start_log(n_steps, pr, out=block)
        k = 0
        at_stop = False  # a limit constraint active at some event
        while k < n_steps:
            if k % ctl_every == 0:
                t = k * dt
                S = d.act[act_index]  # (N_STATES, N): row j is state j of every machine
                x_meas = d.actuator_length[lift0] - retracted
                if noisy_measure:
                    ys = [
                        sensors[i].measure(
                            float(S[DISP][i]), float(S[P_A][i]), float(S[P_B][i]), xm
                        )
                        for i, xm in enumerate(x_meas.tolist())
                    ]
                    y0, y1, y2, y_x = (np.array(col) for col in zip(*ys))
                else:
                    y0, y1, y2, y_x = S[DISP], S[P_A], S[P_B], x_meas
                u_raw: Any = float(joystick[k]) if shared_joystick else joystick[:, k]
                if per_machine:
                    planned_l, future_l = [], []
                    for i, (ctl, ref) in enumerate(zip(controllers, references)):
                        u_i = u_raw if shared_joystick else float(u_raw[i])
                        u_delayed = ref.push(sensors[i].joystick(u_i))
                        planned_i, queued = ctl.plan_m3(
                            u_delayed, ref.contents(), float(obs.load[i]), float(y2[i])
                        )
                        planned_l.append(planned_i)
                        future_l.append(
                            (queued + [queued[-1] if queued else planned_i] * n_h)[: n_h - 1]
                        )
                    planned: Any = np.array(planned_l)
                    future = [np.array(col) for col in zip(*future_l)] if n_h > 1 else []
                else:
                    ctl, ref = controllers[0], references[0]
                    u_delayed = ref.push(sensors[0].joystick(u_raw))
                    planned, queued = ctl.plan_m3(u_delayed, ref.contents())
                    future = (queued + [queued[-1] if queued else planned] * n_h)[: n_h - 1]
                i_ob = k // ctl_every
                pred = obs.update(y0, y1, y2, planned, future, y_x)
                ob["dp_pred_pa"][i_ob] = pred
                dp_meas = y1 - y2
                disp_cmd = planned
                if predictive:
                    disp_cmd = np.array(
                        [
                            ctl.govern_m3(planned_l[i], dpm, pr)
                            for i, (ctl, dpm, pr) in enumerate(
                                zip(controllers, dp_meas.tolist(), ob["dp_pred_pa"][i_ob])
                            )
                        ]
                    )
                    changed = disp_cmd != planned
                    if changed.any():
                        obs.shift_input(changed, disp_cmd - planned)
                const, extra, alarms = obs.baselines(disp_cmd, u_prev, dp_meas, pred, margin, arm)
                u_prev = disp_cmd
                ob["dp_pred_constant_pa"][i_ob] = const
                ob["dp_pred_extrapolated_pa"][i_ob] = extra
                ob["t_s"][i_ob] = t
                ob["dp_hat_pa"][i_ob] = obs.dp_hat
                ob["load_force_hat_n"][i_ob] = obs.load
                ob["alarm"][i_ob] = alarms[0]
                ob["alarm_constant"][i_ob] = alarms[1]
                ob["alarm_extrapolated"][i_ob] = alarms[2]
            if k % tf_every == 0:
                i_tf = k // tf_every
                tf_t[i_tf] = k * dt
                mujoco.mj_kinematics(m, d)  # poses at t_k, as simulate() takes them
                tf_pos[i_tf] = d.xpos[fleet.tf_body]
                tf_quat[i_tf] = d.xquat[fleet.tf_body]
            nxt = next_event(k, n_steps, ctl_every, tf_every, n_transport)
            o_cmd[:, k:nxt] = np.reshape(disp_cmd, (-1, 1))
            applied = o_cmd[:, k - n_transport] if k >= n_transport else 0.0
            if native:
                float_slots[:, nat.F_CMD] = applied
            else:
                for act, u in zip(actuators, np.broadcast_to(applied, (N,)).tolist()):
                    act.disp_cmd_m3 = u
            mujoco.mj_step(m, d, nstep=nxt - k)
            at_stop = at_stop or d.nefc > 0
            k = nxt
        rows = [act.stop_log() for act in actuators]
    finally:
        for act in installed:
            act.uninstall()
    wall = time.perf_counter() - wall0
    if any(r != n_steps for r in rows):
        raise RuntimeError(f"the actuators logged {min(rows)} of {n_steps} steps")
    if at_stop and N > 1:
        warnings.warn(
            f"{sc0.name}: a machine of this batch reached an end stop; there the fleet's "
            "constraint solve can differ from simulate() (see skidsteer.batch)",
            BatchEndStopWarning,
            stacklevel=3,
        )

    # -- per run: the derived signals of simulate(), for all machines at once ------------------
    # (one call per distinct plant: the derived signals take the parameters as scalars)
    pose = logged[:, :, N_STATES + 1 :]
    arms = pose[:, :, 2]
    torque = fleet.gravity_torque_nm(pose[:, :, 3:6])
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
            x_m=pose[rows_of, :, 0] - retracted,
            v_mps=pose[rows_of, :, 1],
            disp_cmd_m3=o_cmd[rows_of],
            operator_cmd=joystick if shared_joystick else joystick[rows_of],
            load_force_n=torque[rows_of] / arms[rows_of],
            m_eq_kg=j_d[rows_of, None] / (arms[rows_of] * arms[rows_of]),
            params=plant_hp,
        )
        for r, i in enumerate(range(N) if len(by_key) == 1 else rows_of.tolist()):
            # Machine i's row of each (M, T) column (a view: contiguous), the shared copied.
            outs[i] = {k: v[r] if v.ndim == 2 else v.copy() for k, v in columns.items()}
            energy_of[i] = {k: float(v[r]) for k, v in energies.items()}
    runs = []
    for i in range(N):
        out, energy = outs[i], energy_of[i]
        o = {key: ob[key][:, i].copy() for key in OBSERVER_SIGNALS}
        o["horizon_s"][:] = op.horizon_s
        for key in ("alarm", "alarm_constant", "alarm_extrapolated"):
            o[key] = o[key].astype(bool)
        run = Run(
            scs[i],
            rp,
            seeds[i],
            out,
            tf_t.copy(),
            TF_BODIES,
            np.ascontiguousarray(tf_pos[:, i]),
            np.ascontiguousarray(tf_quat[:, i]),
            wall / N,
            observer=o,
        )
        run.extra["controller"] = controllers[0].name
        run.extra["energy_j"] = energy
        run.extra["circuit_state"] = logged[i, :, :N_STATES].copy()
        if plants[i]:
            run.extra["plant_overrides"] = dict(plant_keys[i])
        runs.append(run)
    return runs


def run_and_score(
    scenario: Scenario | str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    controller: str | None = None,
    plant_overrides: dict[str, float] | None = None,
    threads: int | None = None,
) -> list[dict[str, Any]]:
    """``skidsteer.evaluation``'s run-and-score job for a chunk of payloads, as one batch."""
    from skidsteer.evaluation import score_arrays

    runs = simulate_batch(
        scenario,
        payloads_kg,
        overrides,
        seed,
        controller=controller,
        plant_overrides=plant_overrides,
        threads=threads,
    )
    return [
        {"payload_kg": float(p), "summary": r.summary(), "score": score_arrays(r.boom, r.observer)}
        for p, r in zip(payloads_kg, runs)
    ]


def sweep(
    scenario: str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
    chunks: int | None = None,
    controller: str | None = None,
    plant_overrides: dict[str, float] | None = None,
) -> list[dict[str, Any]]:
    """:func:`skidsteer.evaluation.sweep` with the runs batched: the same results (the runs
    are the single runs, bit for bit), ``chunks`` batches (default: 1 without an executor, 2
    with one) spread over ``executor`` (a process pool, a Dask client's executor, ...);
    ``controller`` replaces the scenario's (``baseline`` or ``predictive``);
    ``plant_overrides`` change the machines only (the observer keeps the nominal model)."""
    payloads = [float(p) for p in payloads_kg]
    parts = _split(len(payloads), chunks or (2 if executor is not None else 1))
    plant = dict(plant_overrides or {})
    jobs = [
        ([payloads[i] for i in part], dict(overrides or {}), seed, controller, plant)
        for part in parts
    ]
    results: list[dict[str, Any]] = []
    if executor is None:
        for chunk, ov, sd, ctl, pl in jobs:
            results.extend(run_and_score(scenario, chunk, ov, sd, ctl, pl))
            if progress:
                progress(len(results), len(payloads))
        return results
    # One thread per task: the executor's workers are the parallelism.
    futures = [executor.submit(run_and_score, scenario, *job, 1) for job in jobs]
    for f in futures:
        results.extend(f.result())
        if progress:
            progress(len(results), len(payloads))
    return results
