"""N loaders in one MuJoCo model: the machines every run steps (one for ``simulate``).

The machines are copies of the Plant's loader, hydraulic actuators included (prefix
``m<i>/``), non-interacting: the loader has no contacts. Each machine's rows of the combined
model are computed by the same code as its own model (tree-local dynamics: the tyres are
force-clamped actuators, not contacts, so no constraint couples the machines), so a machine of a
fleet of many steps bit for bit as a fleet of one, except while machines sit on an end stop
(see :class:`skidsteer.run.simulation.BatchEndStopWarning`).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from hydraulics.actuator import hydraulic_actuator_spec
from hydraulics.circuit import N_STATES
from skidsteer.machine.multibody import (
    BOOM_JOINT,
    FRAME_HEAVE_JOINT,
    FRAME_PITCH_JOINT,
    FRAME_SURGE_JOINT,
    LIFT_TENDONS,
    TILT_ACTUATOR,
    TILT_JOINT,
    TYRES,
    Machine,
    compile_spec,
    payload_inertial,
    payload_spec,
    rest_pose,
    set_payload,
    tyre_coefficients,
    tyre_force_n,
    validate_payload_kg,
)
from skidsteer.signals import TF_BODIES

__all__ = ["Fleet", "compile_fleet"]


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
        self.surge_qpos = ids(lambda s: m.joint(s).qposadr[0], FRAME_SURGE_JOINT)
        self.heave_qpos = ids(lambda s: m.joint(s).qposadr[0], FRAME_HEAVE_JOINT)
        self.pitch_qpos = ids(lambda s: m.joint(s).qposadr[0], FRAME_PITCH_JOINT)
        self.heave_dof = ids(lambda s: m.joint(s).dofadr[0], FRAME_HEAVE_JOINT)
        self.pitch_dof = ids(lambda s: m.joint(s).dofadr[0], FRAME_PITCH_JOINT)
        self.surge_dof = ids(lambda s: m.joint(s).dofadr[0], FRAME_SURGE_JOINT)
        self.tyre_act = np.stack([ids(lambda s: m.actuator(s).id, t) for t in TYRES], axis=1)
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
            self.heave_qpos,
            self.pitch_qpos,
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

    def gravity_torque_nm(self, subtree_com: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Torques of gravity about each boom pivot, from logged subtree centres and pivot
        positions (N, T, 3): the pivot moves with the frame. The pivot's axis is the frame's
        y axis, which pitch leaves where it is."""
        m, d = self.model, self.data
        out = np.empty(subtree_com.shape[:2])
        for i in range(subtree_com.shape[0]):
            joint = int(self.boom_joint[i])
            weight = m.body_subtreemass[self.boom_body[i]] * m.opt.gravity
            lever = subtree_com[i] - anchor[i]
            out[i] = -(np.cross(lever, weight) @ d.xaxis[joint])
        return out

    def frame_losses_j(
        self, t_s: np.ndarray, frame_log: np.ndarray, columns: dict[str, np.ndarray]
    ) -> dict[str, float]:
        """Energy the frame's dampers dissipate over a run (J): each tyre's damper while it
        pushes (c (dL/dt)^2; the spring part stores, the clamped tyre carries nothing) and the
        surge damper (c_x v^2). ``frame_log`` is one machine's logged heave, pitch, their
        rates and the surge rate (T, 5); ``columns`` its recorded tyre forces."""
        m = self.model
        heave_v, pitch_v, surge_v = frame_log[:, 2], frame_log[:, 3], frame_log[:, 4]
        tyres = np.zeros_like(t_s)
        for k, name in enumerate(TYRES):
            act = int(self.tyre_act[0, k])
            heave_coef, pitch_coef = tyre_coefficients(m, int(m.actuator_trnid[act, 0]))
            rate = heave_coef * heave_v + pitch_coef * pitch_v
            pushing = columns[f"{name}_force_n"] > 0.0
            tyres += np.where(pushing, -m.actuator_biasprm[act, 2] * rate * rate, 0.0)
        c_x = float(m.dof_damping[self.surge_dof[0]])
        return {
            "loss_tyre_damping_j": float(np.trapezoid(tyres, t_s)),
            "loss_surge_damping_j": float(np.trapezoid(c_x * surge_v * surge_v, t_s)),
        }

    def frame_signals(
        self,
        heave_m: np.ndarray,
        pitch_rad: np.ndarray,
        heave_mps: np.ndarray,
        pitch_rad_s: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """The frame's recorded signals from its logged heave and pitch (N, T) and their
        rates: heave, pitch and each tyre's ground force, the tyre actuator's law
        (:func:`skidsteer.machine.multibody.tyre_force_n`) on its tendon's length and velocity."""
        m = self.model
        out = {"frame_heave_m": heave_m, "frame_pitch_rad": pitch_rad}
        for k, name in enumerate(TYRES):
            act = int(self.tyre_act[0, k])
            heave_coef, pitch_coef = tyre_coefficients(m, int(m.actuator_trnid[act, 0]))
            out[f"{name}_force_n"] = tyre_force_n(
                heave_coef * heave_m + pitch_coef * pitch_rad,
                heave_coef * heave_mps + pitch_coef * pitch_rad_s,
                m.actuator_biasprm[act],
                m.actuator_forcerange[act],
            )
        return out
