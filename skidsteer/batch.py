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
* the observer is :func:`observer.predictive.observer_step` on arrays; sensors, controllers and
  delay lines are the single run's objects (one per machine where they hold state or noise).

One caveat: MuJoCo solves the constraints of all machines together, so while machines sit on
an end stop (an active tendon or joint limit) their solutions can differ from the single runs'
in the last bits (tests/test_batch.py bounds it at 1e-9 relative; the built-in scenarios never
reach the stops). ``load_force_n`` comes from the boom subtree's centre of mass, equal to
:meth:`~skidsteer.machine.Machine.gravity_torque_nm`'s per-body sum to about 5e-16.

With ``executor``, :func:`simulate_batch` spreads chunks of payloads over processes (or a
Dask cluster); threads gain nothing here (the Python between two events holds the GIL).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from typing import Any

import mujoco
import numpy as np

from hydraulics.actuator import HydraulicActuator, hydraulic_actuator_spec
from hydraulics.circuit import (
    DISP,
    N_STATES,
    P_A,
    P_B,
    P_L,
    S_A,
    S_B,
    holding_pressure_a,
    initial_state,
)
from hydraulics.valves import check_valve_target_opening
from observer.predictive import (
    PredictiveObserver,
    observer_predict,
    observer_step,
)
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
    payload_spec,
    set_payload,
    validate_payload_kg,
)
from skidsteer.params import RunParams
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

__all__ = ["Fleet", "run_and_score", "simulate_batch", "sweep"]


def _tanh(a: np.ndarray) -> np.ndarray:
    return np.fromiter(map(math.tanh, a.tolist()), float, len(a))


def _log(a: np.ndarray) -> np.ndarray:
    return np.fromiter(map(math.log, a.tolist()), float, len(a))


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


class Fleet:
    """N loaders in one MjModel (prefix ``m<i>/``), each with the Plant's hydraulic actuators.

    ``machine`` is a single :class:`~skidsteer.machine.Machine` (first payload) for everything
    that does not depend on the payload (kinematics, end stops, gains).
    """

    def __init__(self, payloads_kg: Sequence[float], timestep_s: float) -> None:
        self.payloads_kg = [float(p) for p in payloads_kg]
        single = payload_spec(self.payloads_kg[0])
        single.option.timestep = timestep_s
        hydraulic_actuator_spec(single, LIFT_TENDONS)
        self.machine = Machine(self.payloads_kg[0], model=single.compile())
        parent = mujoco.MjSpec()
        _copy_option(parent.option, single.option)
        # One parse for all: the geoms are all visual (no contacts, explicit inertials), so
        # they leave the dynamics alone and only cost kinematics; then a copy per payload.
        base = payload_spec(self.payloads_kg[0])
        base.option.timestep = timestep_s
        hydraulic_actuator_spec(base, LIFT_TENDONS)  # the Plant's actuators, one circuit each
        for geom in list(base.geoms):
            base.delete(geom)
        for i, p in enumerate(self.payloads_kg):
            child = base.copy()
            set_payload(child, validate_payload_kg(p))
            parent.worldbody.add_frame().attach_body(child.body("frame"), f"m{i}/", "")
        self.model = parent.compile()
        _copy_option(self.model.opt, self.machine.model.opt)
        self.data = mujoco.MjData(self.model)
        m = self.model
        n = len(self.payloads_kg)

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
        mach = self.machine
        self.retracted_length_m = mach.retracted_length_m
        self.stroke_m = mach.stroke_m
        # Bodies of one machine's boom subtree (boom, bucket, payload), in body order.
        sm = mach.model
        boom = int(sm.body("boom").id)
        self.subtree_size = sum(1 for b in range(sm.nbody) if _ancestor(sm, b, boom))

    def pose(self, phi_rad: float) -> None:
        """Machine.pose for every machine: boom at ``phi_rad``, bucket held, at rest."""
        m, d = self.model, self.data
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[self.boom_qpos] = phi_rad
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        kp = self.machine.tilt_kp
        d.ctrl[self.tilt_act] = d.qpos[self.tilt_qpos] + d.qfrc_bias[self.tilt_dof] / kp
        mujoco.mj_forward(m, d)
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
        """Torques of gravity about each boom pivot, from logged subtree centres (T, N, 3)."""
        m, d = self.model, self.data
        out = np.empty(subtree_com.shape[:2])
        for i in range(subtree_com.shape[1]):
            joint = int(self.boom_joint[i])
            weight = m.body_subtreemass[self.boom_body[i]] * m.opt.gravity
            lever = subtree_com[:, i] - d.xanchor[joint]
            out[:, i] = -(np.cross(lever, weight) @ d.xaxis[joint])
        return out


class _Observers:
    """PredictiveObserver.update/predict for N machines at once, on arrays (same bits)."""

    def __init__(self, template: PredictiveObserver, n_machines: int) -> None:
        self.t = template
        self.n_machines = n_machines
        self.coefs = template._coefs
        self.table = np.array(template._coefs)  # (side, design, coefficient)
        self.gains = template._gains
        self.coulomb = template._coulomb
        self.x = [np.zeros(n_machines) for _ in range(4)]
        self.integral = np.zeros(n_machines)
        self.load = np.zeros(n_machines)
        self.k: Any = self.coefs[0][len(template.bank) // 2]
        self.started = False
        sch = template.schedule
        if sch is not None:
            self.grid = np.array(template._bank_log_list)
            self.tables = tuple(
                np.asarray(a, dtype=float)
                for a in (sch.extension_m, sch.load0_n, sch.load_per_kg_n)
                + (sch.m_eq0_kg, sch.m_eq_per_kg)
            )

    def _reset(self, y0: np.ndarray, y1: np.ndarray, y2: np.ndarray) -> None:
        t = self.t
        self.x = [y0.copy(), np.zeros(self.n_machines), y1.copy(), y2.copy()]
        loads = [float(t.C_d @ np.array([a, b, c])) for a, b, c in zip(y0, y1, y2)]
        self.load = np.array(loads)
        ki = t.params.load_ki_per_s
        self.integral = self.load / (ki * t.T) if ki > 0 else np.zeros(self.n_machines)
        self.started = True

    def _pick(self, x_m: np.ndarray, dp: np.ndarray) -> None:
        side = np.where(dp >= 0.0, 0, 1)
        if self.t.schedule is None:
            design = np.zeros(self.n_machines, dtype=np.intp)
        else:
            x, l0, l1, m0, m1 = self.tables
            f0 = np.interp(x_m, x, l0)
            f1 = np.interp(x_m, x, l1)
            pmax = self.t.schedule.payload_max_kg
            payload = np.minimum(np.maximum((self.load - f0) / f1, 0.0), pmax)
            m_eq = np.interp(x_m, x, m0) + payload * np.interp(x_m, x, m1)
            lm = _log(m_eq)
            design = np.argmin(np.abs(self.grid[None, :] - lm[:, None]), axis=1)
        if np.all(side == side[0]) and np.all(design == design[0]):
            self.k = self.coefs[int(side[0])][int(design[0])]
        else:
            self.k = np.ascontiguousarray(self.table[side, design].T)

    def update(self, y0, y1, y2, u_now, future, x_m) -> np.ndarray:
        if not self.started:
            self._reset(y0, y1, y2)
        self._pick(x_m, y1 - y2)
        x0, x1, x2, x3 = self.x
        x0, x1, x2, x3, self.integral, self.load = observer_step(
            x0, x1, x2, x3, self.integral, y0, y1, y2, u_now, self.k, self.gains, _tanh
        )
        self.x = [x0, x1, x2, x3]
        return self.predict(future)

    def predict(self, future) -> np.ndarray:
        x0, x1, x2, x3 = self.x
        g = self.gains
        coul = g[5] * _tanh(x1 / g[6]) if self.coulomb else 0.0
        return observer_predict(x0, x1, x2, x3, future, self.load + coul, self.k)

    def shift_input(self, changed: np.ndarray, delta: np.ndarray) -> None:
        """x_hat += B[:, 0] * delta where ``changed`` (the governor's correction)."""
        k = self.k
        for j, col in enumerate((40, 42, 44, 46)):
            self.x[j] = np.where(changed, self.x[j] + k[col] * delta, self.x[j])

    @property
    def dp_hat(self) -> np.ndarray:
        return self.x[2] - self.x[3]


def _alarms(dp: np.ndarray, pred: np.ndarray, margin: float, arm: float) -> np.ndarray:
    """observer.predictive.alarm over machines."""
    return (np.abs(dp) >= arm) & np.where(dp >= 0.0, pred < margin, pred > -margin)


def _split(n: int, parts: int) -> list[range]:
    parts = max(1, min(parts, n))
    edges = [round(i * n / parts) for i in range(parts + 1)]
    return [range(a, b) for a, b in zip(edges, edges[1:]) if b > a]


def simulate_batch(
    scenario: Scenario | str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int | Sequence[int] = 0,
    params: RunParams | None = None,
    controller: str | None = None,
    *,
    executor: Executor | None = None,
    chunks: int | None = None,
    plant_overrides: dict[str, float] | None = None,
) -> list[Run]:
    """:func:`~skidsteer.simulation.simulate` of ``scenario`` at every payload, all at once.

    Returns one :class:`~skidsteer.simulation.Run` per payload, in order, equal to what
    ``simulate(scenario, payload_kg=p, overrides=..., seed=s, params=..., controller=...)``
    returns (see the module docstring); ``seed`` is one seed for all or one per payload.
    ``wall_s`` of each run is its share of the batch loop. With ``executor`` the payloads are
    cut into ``chunks`` (default 2) contiguous batches, each run in one task (results in
    order).
    """
    payloads = [float(p) for p in payloads_kg]
    if not payloads:
        return []
    seeds = [seed] * len(payloads) if isinstance(seed, int) else list(seed)
    if len(seeds) != len(payloads):
        raise ValueError(f"got {len(seeds)} seeds for {len(payloads)} payloads")
    if executor is not None:
        parts = _split(len(payloads), chunks or 2)
        futures = [
            executor.submit(
                simulate_batch,
                scenario,
                [payloads[i] for i in part],
                overrides,
                [seeds[i] for i in part],
                params,
                controller,
                plant_overrides=plant_overrides,
            )
            for part in parts
        ]
        return [run for f in futures for run in f.result()]
    return _simulate_batch(
        scenario,
        payloads,
        overrides,
        seeds,
        params,
        controller,
        plant_overrides,
    )


def _simulate_batch(
    scenario: Scenario | str,
    payloads: list[float],
    overrides: dict[str, float] | None,
    seeds: list[int],
    params: RunParams | None,
    controller_name: str | None,
    plant_overrides: dict[str, float] | None = None,
) -> list[Run]:
    # -- the set-up of simulate(), once ---------------------------------------------------------
    sc0 = resolve(scenario) if isinstance(scenario, str) else scenario
    if controller_name is not None:
        import dataclasses

        sc0 = dataclasses.replace(sc0, controller=controller_name)
    scs = [with_payload(sc0, p) for p in payloads]
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ValueError(f"seed={s!r} must be a non-negative integer")
    rp, ctl_every = run_params(sc0, overrides, params)
    hp = rp.hydraulics  # what the observers and the controllers are designed with
    plant_hp = plant_params(rp, plant_overrides)  # the machines'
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
    # One controller and one reference line for all unless they hold per-machine state.
    per_machine = predictive or bool(sp.command_noise)
    controllers = [make_controller() for _ in range(N if per_machine else 1)]
    n_ref = samples(rp.control.reference_delay_s, rp.control.period_s)
    references = [DelayLine(n_ref) for _ in controllers]

    op = rp.observer
    template = PredictiveObserver(hp, op, kinematic_schedule() if op.scheduled >= 0.5 else None)
    obs = _Observers(template, N)
    n_h = template.n

    n_steps = int(math.floor(sc0.duration_s / dt + 0.5))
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
    mach = fleet.machine
    if abs(mach.stroke_m - plant_hp.cylinder.stroke_m) > 1e-3:
        raise ValueError(
            f"hydraulics.cylinder.stroke_m={plant_hp.cylinder.stroke_m!r} does not match "
            f"the model's tendon range {mach.stroke_m:.4f} m (models/skidsteer.xml)"
        )
    lo, hi = mach.lift_range_rad()
    end_margin_rad = 0.02  # start clear of the end stops
    phi0 = lo + end_margin_rad + sc0.start_fraction * (hi - lo - 2 * end_margin_rad)
    native = rp.simulation.native >= 0.5
    retracted = mach.retracted_length_m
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
    p_l = plant_hp.charge.relief_setting_pa
    for i in range(N):
        act = HydraulicActuator(
            m,
            d,
            plant_hp,
            fleet.lift_names[i],
            retracted,
            native=native,
            slots=(int_slots[i], float_slots[i]) if native else None,
        )
        s = initial_state(plant_hp, holding_pressure_a(loads[i], p_l, plant_hp), p_l)
        s[S_A] = check_valve_target_opening(s[P_A], s[P_B], s[P_L], plant_hp.pocv)
        s[S_B] = check_valve_target_opening(s[P_B], s[P_A], s[P_L], plant_hp.pocv)
        s[DISP] = 0.0
        act.set_state(s)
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
    joystick = scs[0].joystick(np.arange(n_steps) * dt)
    o_cmd = np.zeros((n_steps, N))  # V_d per step and machine (held between control samples)
    margin, arm = op.alarm_margin_pa, op.alarm_arm_pa
    n_transport = samples(rp.control.transport_delay_s, dt)  # D/A delay in plant steps
    disp_cmd: Any = np.zeros(N)
    u_prev: Any = 0.0

    act_index, lift0 = fleet.act_index, fleet.lift_ids[0]
    installed: list[HydraulicActuator] = []
    logs: list[np.ndarray] = []
    wall0 = time.perf_counter()
    try:
        for act in actuators:
            installed.append(act.install())
        mujoco.mj_forward(m, d)  # Plant.install
        logs = [act.start_log(n_steps, pr) for act, pr in zip(actuators, probes)]
        k = 0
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
                u_raw = float(joystick[k])
                if per_machine:
                    planned_l, future_l = [], []
                    for i, (ctl, ref) in enumerate(zip(controllers, references)):
                        u_delayed = ref.push(sensors[i].joystick(u_raw))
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
                ob["dp_pred_constant_pa"][i_ob] = obs.predict([disp_cmd] * (n_h - 1))
                ob["dp_pred_extrapolated_pa"][i_ob] = obs.predict(
                    [disp_cmd + (disp_cmd - u_prev) * float(j) for j in range(1, n_h)]
                )
                u_prev = disp_cmd
                ob["t_s"][i_ob] = t
                ob["dp_hat_pa"][i_ob] = obs.dp_hat
                ob["load_force_hat_n"][i_ob] = obs.load
                ob["alarm"][i_ob] = _alarms(dp_meas, pred, margin, arm)
                ob["alarm_constant"][i_ob] = _alarms(
                    dp_meas, ob["dp_pred_constant_pa"][i_ob], margin, arm
                )
                ob["alarm_extrapolated"][i_ob] = _alarms(
                    dp_meas, ob["dp_pred_extrapolated_pa"][i_ob], margin, arm
                )
            if k % tf_every == 0:
                i_tf = k // tf_every
                tf_t[i_tf] = k * dt
                mujoco.mj_kinematics(m, d)  # poses at t_k, as simulate() takes them
                tf_pos[i_tf] = d.xpos[fleet.tf_body]
                tf_quat[i_tf] = d.xquat[fleet.tf_body]
            nxt = next_event(k, n_steps, ctl_every, tf_every, n_transport)
            o_cmd[k:nxt] = disp_cmd
            applied = o_cmd[k - n_transport] if k >= n_transport else 0.0
            if native:
                float_slots[:, nat.F_CMD] = applied
            else:
                for act, u in zip(actuators, np.broadcast_to(applied, (N,)).tolist()):
                    act.disp_cmd_m3 = u
            mujoco.mj_step(m, d, nstep=nxt - k)
            k = nxt
        rows = [act.stop_log() for act in actuators]
    finally:
        for act in installed:
            act.uninstall()
    wall = time.perf_counter() - wall0
    if any(r != n_steps for r in rows):
        raise RuntimeError(f"the actuators logged {min(rows)} of {n_steps} steps")

    # -- per run: the derived signals of simulate() ---------------------------------------------
    torque = fleet.gravity_torque_nm(
        np.stack([log[:, N_STATES + 4 : N_STATES + 7] for log in logs], axis=1)
    )
    t_s = np.arange(n_steps) * dt
    runs = []
    for i in range(N):
        log = logs[i]
        pose = log[:, N_STATES + 1 :]
        arms = pose[:, 2]
        out, energy = boom_signals(
            t_s.copy(),
            log[:, :N_STATES],
            phi_rad=log[:, N_STATES].copy(),
            x_m=pose[:, 0] - retracted,
            v_mps=pose[:, 1].copy(),
            disp_cmd_m3=o_cmd[:, i].copy(),
            operator_cmd=joystick.copy(),
            load_force_n=torque[:, i] / arms,
            m_eq_kg=j_d[i] / (arms * arms),
            params=plant_hp,
        )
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
        if plant_overrides:
            run.extra["plant_overrides"] = dict(sorted(plant_overrides.items()))
        runs.append(run)
    return runs


def run_and_score(
    scenario: Scenario | str,
    payloads_kg: Sequence[float],
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    controller: str | None = None,
    plant_overrides: dict[str, float] | None = None,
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
    futures = [executor.submit(run_and_score, scenario, *job) for job in jobs]
    for f in futures:
        results.extend(f.result())
        if progress:
            progress(len(results), len(payloads))
    return results
