"""The simulation loop: operator -> delay -> control -> pump -> MuJoCo, with sensors and logging.

One plant step per ``simulation.timestep_s`` (1 ms); the digital controller (and the observer,
when there is one) every ``control.period_s`` (5 ms), holding V_d in between (zero-order hold).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from hydraulics.circuit import (
    DISP,
    N_STATES,
    P_A,
    P_B,
    P_L,
    S_A,
    S_B,
    HydraulicParams,
    cylinder_force,
    flows,
    quadrant,
)
from hydraulics.friction import friction_force
from observer.predictive import (
    KinematicSchedule,
    PredictiveObserver,
    alarm,
)
from skidsteer.control import (
    BaselineVelocityController,
    DelayLine,
    PredictiveVelocityController,
    samples,
)
from skidsteer.energy import energy_balance
from skidsteer.machine import BOOM_JOINT, PAYLOAD_MAX_KG, Machine
from skidsteer.params import RunParams
from skidsteer.plant import Plant
from skidsteer.scenarios import Scenario, resolve, with_payload
from skidsteer.sensors import Sensors

BOOM_SIGNALS = (
    "t_s",
    "phi_rad",
    "x_m",
    "v_mps",
    "p_a_pa",
    "p_b_pa",
    "dp_pa",
    "p_charge_pa",
    "disp_m3",
    "disp_cmd_m3",
    "operator_cmd",
    "quadrant",
    "load_force_n",
    "m_eq_kg",
    "friction_n",
    "cylinder_force_n",
    "charge_flow_m3_s",
)
TF_BODIES = ("boom", "bucket", "payload")
OBSERVER_SIGNALS = (
    "t_s",
    "dp_hat_pa",
    "dp_pred_pa",
    "horizon_s",
    "load_force_hat_n",
    "alarm",
    "dp_pred_constant_pa",
    "dp_pred_extrapolated_pa",
    "alarm_constant",
    "alarm_extrapolated",
)
# What the loop collects per control sample (the horizon is a constant), in that order.
OBSERVER_COLUMNS = tuple(k for k in OBSERVER_SIGNALS if k != "horizon_s")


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
            from skidsteer.plant import plant_mjcf_xml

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


def gravity_torque_nm(mach: Machine, subtree_com: np.ndarray) -> np.ndarray:
    """Machine.gravity_torque_nm for logged centres of mass of the boom subtree (T, 3), all at
    once: the subtree's weight at its centre of mass (the frame is welded: axis and anchor are
    fixed). Equal to the per-body sum to rounding (5e-16 relative)."""
    m, d = mach.model, mach.data
    joint = m.joint(BOOM_JOINT).id
    weight = m.body_subtreemass[mach.boom_body_id] * m.opt.gravity
    return -(np.cross(subtree_com - d.xanchor[joint], weight) @ d.xaxis[joint])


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
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The ``/boom/state`` columns (in ``BOOM_SIGNALS`` order) and the energy balance of a
    run, from its logged circuit states (T, N_STATES) and motion (T,): the derived signals
    are the same pure functions as the step, vectorised over the run. The batch passes many
    machines at once, (M, T, N_STATES) and (M, T) (``t_s`` and ``operator_cmd`` stay (T,)):
    the same element-wise arithmetic, so the same bits per machine. Shared by simulate() and
    the batch, so both derive them alike."""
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
        ],
        axis=-1,
    )
    out["dp_pa"] = out["p_a_pa"] - out["p_b_pa"]
    out["quadrant"] = quadrant(out["disp_m3"], out["dp_pa"]).astype(float)
    out["friction_n"] = friction_force(out["v_mps"], out["p_a_pa"], out["p_b_pa"], params.friction)
    out["cylinder_force_n"] = cylinder_force(state, out["v_mps"], params, out["friction_n"])
    q = flows(state, params)
    out["charge_flow_m3_s"] = q.charge_line_out
    energy = energy_balance(
        out["t_s"], state, out["v_mps"], out["load_force_n"], params, q, out["friction_n"]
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


def next_event(k: int, n_steps: int, ctl_every: int, tf_every: int, n_transport: int) -> int:
    """The first step after ``k`` at which Python must act: a control sample, a /tf sample,
    the transport delay handing on a new command, or the end; MuJoCo runs the steps between
    in one ``mj_step(nstep=...)``."""
    return min(
        n_steps,
        (k // ctl_every + 1) * ctl_every,
        (k // tf_every + 1) * tf_every,
        n_transport + ((k - n_transport) // ctl_every + 1) * ctl_every,
    )


def simulate(
    scenario: Scenario | str,
    payload_kg: float | None = None,
    overrides: dict[str, float] | None = None,
    seed: int = 0,
    params: RunParams | None = None,
    controller: str | None = None,
    plant_overrides: dict[str, float] | None = None,
) -> Run:
    """Run ``scenario`` headless and return its signals.

    ``payload_kg`` replaces the scenario's payload; ``overrides`` (dotted names, see
    ``skidsteer params``) are applied after the scenario's own; ``seed`` feeds the sensor noise.
    ``plant_overrides`` (``hydraulics.*`` names) change the machine only: the observer and the
    controller keep the parameters above, as a real controller keeps its nominal model
    (robustness studies). ``run.params`` are those nominal ones; the recording names both.
    """
    sc = resolve(scenario) if isinstance(scenario, str) else scenario
    if payload_kg is not None:
        sc = with_payload(sc, payload_kg)
    if controller is not None:
        sc = dataclasses.replace(sc, controller=controller)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer")
    seed = int(seed)
    rp, ctl_every = run_params(sc, overrides, params)
    plant_overrides = dict(plant_overrides or {})
    hp = rp.hydraulics  # what the observer and the controller are designed with
    plant_hp = plant_params(rp, plant_overrides)
    dt = rp.simulation.timestep_s
    rng = np.random.default_rng(seed)
    sensors = Sensors(rp.sensors, rng)
    if sc.controller == "predictive":
        controller = PredictiveVelocityController(hp, rp.control, rp.predictive)
    else:
        controller = BaselineVelocityController(hp, rp.control)
    n_ref = samples(rp.control.reference_delay_s, rp.control.period_s)
    reference = DelayLine(n_ref)
    n_transport = samples(rp.control.transport_delay_s, dt)  # D/A delay in plant steps

    op = rp.observer
    obs = PredictiveObserver(hp, op, kinematic_schedule() if op.scheduled >= 0.5 else None)
    n_h = obs.n

    n_steps = int(math.floor(sc.duration_s / dt + 0.5))
    n_obs = (n_steps + ctl_every - 1) // ctl_every
    ob = {k: np.zeros(n_obs) for k in OBSERVER_SIGNALS}
    u_prev = 0.0
    tf_every = max(1, samples(1.0 / rp.simulation.tf_rate_hz, dt))
    o_cmd = np.zeros(n_steps)  # V_d per step (held between control samples)
    n_tf = (n_steps + tf_every - 1) // tf_every
    tf_t = np.zeros(n_tf)
    tf_pos = np.zeros((n_tf, len(TF_BODIES), 3))
    tf_quat = np.zeros((n_tf, len(TF_BODIES), 4))

    native = rp.simulation.native >= 0.5
    plant = Plant(sc.payload_kg, plant_hp, timestep_s=dt, native=native)
    lo, hi = plant.lift_range_rad
    end_margin_rad = 0.02  # start clear of the end stops
    phi0 = lo + end_margin_rad + sc.start_fraction * (hi - lo - 2 * end_margin_rad)
    plant.rest(phi0)
    mach = plant.machine
    m, d = plant.model, plant.data
    body_ids = [m.body(b).id for b in TF_BODIES]
    act_id = mach.lift_actuator_ids[0]
    moment_adr = int(d.moment_rowadr[act_id])
    j_d = mach.j_d_kg_m2()
    # The moment row of the lift actuator has one entry, the boom DOF (bucket held rigid).
    assert int(d.moment_colind[moment_adr]) == mach.boom_dof_adr
    disp_cmd = 0.0
    # The actuator callback logs every step (state and the probes below) into one buffer, so
    # MuJoCo runs the steps between two events (control sample, /tf sample, the transport
    # delay handing on a new command) in one mj_step(nstep=...) call. The joystick is sampled
    # in one np.interp (the same values as one call per step).
    joystick = sc.joystick(np.arange(n_steps) * dt)
    state_view = plant.state
    length = d.actuator_length
    com = mach.boom_body_id * 3
    probes = [
        (d.qpos, mach.boom_qpos_adr),
        (d.actuator_length, act_id),
        (d.actuator_velocity, act_id),
        (d.actuator_moment, moment_adr),
        (d.subtree_com.reshape(-1), com),
        (d.subtree_com.reshape(-1), com + 1),
        (d.subtree_com.reshape(-1), com + 2),
    ]
    predictive = controller.name == "predictive"
    margin, arm = op.alarm_margin_pa, op.alarm_arm_pa
    samples_out: list[tuple[float, ...]] = []  # one row of OBSERVER_COLUMNS per control sample
    wall0 = time.perf_counter()
    with plant:
        log = plant.actuator.start_log(n_steps, probes)
        k = 0
        while k < n_steps:
            if k % ctl_every == 0:
                s0, s1, s2 = state_view[:3].tolist()
                y_v, y_pa, y_pb, y_x = sensors.measure(
                    s0, s1, s2, float(length[act_id] - mach.retracted_length_m)
                )
                u_delayed = reference.push(sensors.joystick(float(joystick[k])))
                # The delayed reference makes the next inputs known (paper: delay the present).
                planned, queued = controller.plan_m3(
                    u_delayed, reference.contents(), obs.load_hat_n, y_pb
                )
                future = (queued + [queued[-1] if queued else planned] * n_h)[: n_h - 1]
                dp_pred = obs.update_floats(y_v, y_pa, y_pb, planned, future, y_x)
                dp_meas = y_pa - y_pb
                disp_cmd = planned
                if predictive:
                    disp_cmd = controller.govern_m3(planned, dp_meas, dp_pred)
                if disp_cmd != planned:
                    # Eq. 19 is linear in u: move x_hat(k+1) to the input actually applied.
                    obs.x_hat = obs.x_hat + obs.design.B[:, 0] * (disp_cmd - planned)
                pred_const = obs.predict_floats([disp_cmd] * (n_h - 1))
                step_u = disp_cmd - u_prev
                pred_extra = obs.predict_floats([disp_cmd + step_u * j for j in range(1, n_h)])
                u_prev = disp_cmd
                samples_out.append(
                    (
                        k * dt,
                        obs.dp_hat_pa,
                        dp_pred,
                        obs.load_hat_n,
                        alarm(dp_meas, dp_pred, margin, arm),
                        pred_const,
                        pred_extra,
                        alarm(dp_meas, pred_const, margin, arm),
                        alarm(dp_meas, pred_extra, margin, arm),
                    )
                )
            if k % tf_every == 0:
                # The poses MuJoCo holds between steps are from the last step's start: bring
                # them to t_k (changes nothing the next step uses: it recomputes them).
                mujoco.mj_kinematics(m, d)
                i = k // tf_every
                tf_t[i] = k * dt
                tf_pos[i] = d.xpos[body_ids]
                tf_quat[i] = d.xquat[body_ids]
            nxt = next_event(k, n_steps, ctl_every, tf_every, n_transport)
            o_cmd[k:nxt] = disp_cmd
            # The transport delay hands on the command of n steps ago (0 before that).
            plant.actuator.disp_cmd_m3 = o_cmd[k - n_transport] if k >= n_transport else 0.0
            mujoco.mj_step(m, d, nstep=nxt - k)
            k = nxt
        rows = plant.actuator.stop_log()
    wall = time.perf_counter() - wall0

    if rows != n_steps:
        raise RuntimeError(f"the actuator logged {rows} of {n_steps} steps")
    # Row k: what MuJoCo computed during step k from the state entering it, the same instant
    # as the circuit state of row k.
    pose = log[:, N_STATES + 1 :]
    arms = pose[:, 2]
    out, energy = boom_signals(
        np.arange(n_steps) * dt,
        log[:, :N_STATES],
        phi_rad=log[:, N_STATES].copy(),
        x_m=pose[:, 0] - mach.retracted_length_m,
        v_mps=pose[:, 1].copy(),
        disp_cmd_m3=o_cmd,
        operator_cmd=joystick,
        load_force_n=gravity_torque_nm(mach, pose[:, 3:6]) / arms,
        m_eq_kg=j_d / (arms * arms),
        params=plant_hp,
    )
    columns = np.array(samples_out, dtype=float).reshape(-1, len(OBSERVER_COLUMNS))
    for j, key in enumerate(OBSERVER_COLUMNS):
        ob[key] = columns[:, j].copy()
    ob["horizon_s"][:] = op.horizon_s
    for key in ("alarm", "alarm_constant", "alarm_extrapolated"):
        ob[key] = ob[key].astype(bool)
    run = Run(sc, rp, seed, out, tf_t, TF_BODIES, tf_pos, tf_quat, wall, observer=ob)
    run.extra["controller"] = controller.name
    run.extra["energy_j"] = energy
    run.extra["circuit_state"] = log[:, :N_STATES].copy()
    if plant_overrides:
        run.extra["plant_overrides"] = dict(sorted(plant_overrides.items()))
    return run
