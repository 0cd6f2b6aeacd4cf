"""The multibody machine: the MJCF loader model with a payload, and its boom kinematics.

Everything here is read from MuJoCo by name (``boom_pivot``, ``lift_left`` ...), never by index.
The two lift cylinders act in parallel: "the cylinder" below means both together, so forces are
totals and the extension is that of either (they are identical).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
MODEL_XML = MODELS_DIR / "skidsteer.xml"
SCENE_XML = MODELS_DIR / "scene.xml"

#: Twice the rated operating capacity of the 840 kg class: ISO 14397-1 rates a skid-steer's
#: ROC at 50 % of its tipping load, so more than this would tip the machine.
PAYLOAD_MAX_KG = 1680.0

#: Payload heap: a box of soil (half sizes, m) centred on the payload body; models/README.md.
PAYLOAD_HALF_SIZE_M = (0.25, 0.85, 0.12)

LIFT_TENDONS = ("lift_left", "lift_right")
BOOM_JOINT = "boom_pivot"
TILT_JOINT = "bucket_tilt"
TILT_ACTUATOR = "bucket_tilt"


def validate_payload_kg(payload_kg: float) -> float:
    """Return ``payload_kg`` as a float, or raise ValueError naming it and the allowed range."""
    try:
        value = float(payload_kg)
    except (TypeError, ValueError):
        raise ValueError(
            f"payload_kg={payload_kg!r} is not a number; allowed: 0 to {PAYLOAD_MAX_KG:g} kg"
        ) from None
    if not math.isfinite(value) or value < 0.0 or value > PAYLOAD_MAX_KG:
        raise ValueError(
            f"payload_kg={payload_kg!r} is outside the allowed range 0 to {PAYLOAD_MAX_KG:g} kg "
            "(twice the 840 kg rated operating capacity)"
        )
    return value


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec.compile()``, refused with a clear error while a Python-callback hydraulic
    actuator is installed anywhere in the process (MuJoCo's compiler would fail inside it)."""
    from hydraulics.actuator import python_backend_installed

    if python_backend_installed():
        raise RuntimeError(
            "cannot compile a MuJoCo model while a hydraulic actuator with Python callbacks "
            "(simulation.native=0) is installed: MuJoCo calls the callbacks while compiling; "
            "run such runs one at a time, or use the compiled callbacks (simulation.native=1)"
        )
    return spec.compile()


def payload_inertial(payload_kg: float) -> tuple[float, list[float]]:
    """Mass and principal inertia of the payload body: a solid heap box of ``payload_kg``."""
    payload_kg = validate_payload_kg(payload_kg)
    a, b, c = (2.0 * h for h in PAYLOAD_HALF_SIZE_M)
    # MuJoCo rejects an exactly massless leaf; 1 g stands for "empty" (1e-6 of the bucket).
    mass = max(payload_kg, 1e-3)
    return mass, [
        mass * (b * b + c * c) / 12.0,
        mass * (a * a + c * c) / 12.0,
        mass * (a * a + b * b) / 12.0,
    ]


def set_payload(spec: mujoco.MjSpec, payload_kg: float) -> None:
    """Give the spec's payload body ``payload_kg`` with the inertia of a solid heap box."""
    mass, inertia = payload_inertial(payload_kg)
    body = spec.body("payload")
    body.explicitinertial = True
    body.mass = mass
    body.ipos = [0.0, 0.0, 0.0]
    body.inertia = inertia


def payload_spec(payload_kg: float, model_xml: Path = MODEL_XML) -> mujoco.MjSpec:
    """The model as an MjSpec with the payload body's mass and solid-box inertia set."""
    payload_kg = validate_payload_kg(payload_kg)
    spec = mujoco.MjSpec.from_file(str(model_xml))
    set_payload(spec, payload_kg)
    return spec


def load_model(payload_kg: float = 0.0, *, scene: bool = False) -> mujoco.MjModel:
    """Compile the loader model with ``payload_kg`` in the bucket (0 to PAYLOAD_MAX_KG)."""
    spec = payload_spec(payload_kg, SCENE_XML if scene else MODEL_XML)
    return compile_spec(spec)


@dataclass(frozen=True)
class OperatingPoint:
    """The boom's kinematics and loads at one angle (both cylinders together, SI units)."""

    phi_rad: float
    extension_m: float
    dphi_dx_rad_per_m: float
    j_d_kg_m2: float
    m_eq_kg: float
    m_eq_eq4_kg: float
    load_force_n: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def rest_pose(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    phi_rad: float,
    boom_qpos: Any,
    tilt_qpos: Any,
    tilt_dof: Any,
    tilt_actuator: Any,
    tilt_kp: float,
) -> None:
    """Boom(s) at ``phi_rad`` at rest, the bucket held rigid and gravity-balanced; the
    addresses are one machine's ints or a fleet's index arrays (the same arithmetic).

    The tilt servo stands for the locked tilt cylinder: its reference is set so that it
    carries the bucket's gravity at zero error, so the bucket sits exactly at its hinge angle
    and moves rigidly with the boom (the premise of Eq. 4).
    """
    d.qpos[:] = 0.0
    d.qvel[:] = 0.0
    d.qpos[boom_qpos] = phi_rad
    d.ctrl[:] = 0.0
    mujoco.mj_forward(m, d)
    d.ctrl[tilt_actuator] = d.qpos[tilt_qpos] + d.qfrc_bias[tilt_dof] / tilt_kp
    mujoco.mj_forward(m, d)


class Machine:
    """The loader's multibody model with named accessors for the boom and lift cylinders."""

    def __init__(self, payload_kg: float = 0.0, model: mujoco.MjModel | None = None) -> None:
        self.payload_kg = validate_payload_kg(payload_kg)
        self.model = model if model is not None else load_model(self.payload_kg)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.boom_qpos_adr = int(m.joint(BOOM_JOINT).qposadr[0])
        self.boom_dof_adr = int(m.joint(BOOM_JOINT).dofadr[0])
        self.tilt_qpos_adr = int(m.joint(TILT_JOINT).qposadr[0])
        self.tilt_dof_adr = int(m.joint(TILT_JOINT).dofadr[0])
        self.lift_actuator_ids = [int(m.actuator(n).id) for n in LIFT_TENDONS]
        self.lift_tendon_ids = [int(m.tendon(n).id) for n in LIFT_TENDONS]
        self.tilt_actuator_id = int(m.actuator(TILT_ACTUATOR).id)
        self.tilt_kp = float(m.actuator_gainprm[self.tilt_actuator_id, 0])
        lo, hi = m.tendon_range[self.lift_tendon_ids[0]]
        self.retracted_length_m = float(lo)
        self.stroke_m = float(hi - lo)
        self.boom_body_id = int(m.body("boom").id)
        self._boom_joint_id = int(m.joint(BOOM_JOINT).id)
        self._subtree_ids = [b for b in range(m.nbody) if self._in_boom_subtree(b)]
        mujoco.mj_resetDataKeyframe(m, self.data, int(m.keyframe("home").id))
        mujoco.mj_forward(m, self.data)

    # -- pose ---------------------------------------------------------------------------------
    def pose(self, phi_rad: float) -> None:
        """Put the boom at rest at ``phi_rad``, the bucket held rigid and gravity-balanced."""
        m, d = self.model, self.data
        rest_pose(
            m,
            d,
            phi_rad,
            self.boom_qpos_adr,
            self.tilt_qpos_adr,
            self.tilt_dof_adr,
            self.tilt_actuator_id,
            self.tilt_kp,
        )

    def lift_range_rad(self) -> tuple[float, float]:
        """Boom angles at which the cylinders are fully retracted and fully extended."""
        lo = self._angle_at_length(self.retracted_length_m)
        hi = self._angle_at_length(self.retracted_length_m + self.stroke_m)
        return lo, hi

    def _angle_at_length(self, length_m: float) -> float:
        from scipy.optimize import brentq

        lo, hi = self.model.jnt_range[self.model.joint(BOOM_JOINT).id]

        def residual(phi: float) -> float:
            return self.cylinder_length_at(phi) - length_m

        return float(brentq(residual, lo, hi, xtol=1e-12))

    def cylinder_length_at(self, phi_rad: float) -> float:
        """Pin-to-pin cylinder length at boom angle ``phi_rad`` (kinematics only)."""
        d = self.__dict__.get("_scratch")
        if d is None:  # one scratch MjData (allocating one per call was most of a run's set-up)
            d = self._scratch = mujoco.MjData(self.model)
        d.qpos[:] = self.model.qpos0
        d.qpos[self.boom_qpos_adr] = phi_rad
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_tendon(self.model, d)
        return float(d.ten_length[self.lift_tendon_ids[0]])

    # -- named readings of the current pose ---------------------------------------------------
    def boom_angle_rad(self) -> float:
        return float(self.data.qpos[self.boom_qpos_adr])

    def boom_rate_rad_s(self) -> float:
        return float(self.data.qvel[self.boom_dof_adr])

    def cylinder_length_m(self) -> float:
        return float(self.data.actuator_length[self.lift_actuator_ids[0]])

    def extension_m(self) -> float:
        """Piston position x from fully retracted (0) to fully extended (stroke)."""
        return self.cylinder_length_m() - self.retracted_length_m

    def cylinder_velocity_mps(self) -> float:
        return float(self.data.actuator_velocity[self.lift_actuator_ids[0]])

    def moment_arm_m(self) -> float:
        """dx/dphi from MuJoCo's actuator moment (the transmission Jacobian)."""
        m, d = self.model, self.data
        dense = np.zeros((m.nu, m.nv))
        mujoco.mju_sparse2dense(
            dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind
        )
        return float(dense[self.lift_actuator_ids[0], self.boom_dof_adr])

    def dphi_dx_rad_per_m(self) -> float:
        return 1.0 / self.moment_arm_m()

    def j_d_kg_m2(self) -> float:
        """J_D: boom + bucket + payload about the pivot axis, from the body inertias.

        Parallel-axis sum over the boom's subtree (the bucket held rigid); independent of
        MuJoCo's mass matrix, so it checks it.
        """
        m, d = self.model, self.data
        joint = m.joint(BOOM_JOINT).id
        axis = d.xaxis[joint]
        anchor = d.xanchor[joint]
        total = 0.0
        for body in range(m.nbody):
            if not self._in_boom_subtree(body):
                continue
            r = d.xipos[body] - anchor
            r_perp = r - axis * float(axis @ r)
            rot = d.ximat[body].reshape(3, 3)
            inertia_world = rot @ np.diag(m.body_inertia[body]) @ rot.T
            total += m.body_mass[body] * float(r_perp @ r_perp) + float(axis @ inertia_world @ axis)
        return total

    def _in_boom_subtree(self, body: int) -> bool:
        while body > 0:
            if body == self.boom_body_id:
                return True
            body = int(self.model.body_parentid[body])
        return False

    def m_eq_kg(self) -> float:
        """m_eq = 1 / (L M^-1 L^T) from MuJoCo's mass matrix and actuator moment.

        The bucket is held rigid, so the tilt DOF is removed from M (its row is a constraint);
        with the remaining boom DOF this is M_boom / (dx/dphi)^2.
        """
        m, d = self.model, self.data
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        keep = [i for i in range(m.nv) if i != self.tilt_dof_adr]
        mass = full[np.ix_(keep, keep)]
        dense = np.zeros((m.nu, m.nv))
        mujoco.mju_sparse2dense(
            dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind
        )
        lever = dense[self.lift_actuator_ids[0], keep]
        return float(1.0 / (lever @ np.linalg.solve(mass, lever)))

    def m_eq_eq4_kg(self) -> float:
        """Eq. 4: m_eq = J_D (dphi/dx)^2."""
        return self.j_d_kg_m2() * self.dphi_dx_rad_per_m() ** 2

    def gravity_torque_nm(self) -> float:
        """Torque about the pivot needed to hold the boom assembly against gravity, now.

        Computed from the subtree's body positions (cheap enough for every step); at rest it
        equals MuJoCo's bias force on the boom DOF.
        """
        m, d = self.model, self.data
        joint = self._boom_joint_id
        ids = self._subtree_ids
        lever = d.xipos[ids] - d.xanchor[joint]
        weight = m.body_mass[ids, None] * m.opt.gravity[None, :]
        return float(-(np.cross(lever, weight).sum(axis=0) @ d.xaxis[joint]))

    def load_force_n(self) -> float:
        """F_L: the total cylinder force that holds the boom still against gravity."""
        tau_gravity = float(self.data.qfrc_bias[self.boom_dof_adr])
        return tau_gravity / self.moment_arm_m()

    def operating_point(self, phi_rad: float) -> OperatingPoint:
        self.pose(phi_rad)
        return OperatingPoint(
            phi_rad=float(phi_rad),
            extension_m=self.extension_m(),
            dphi_dx_rad_per_m=self.dphi_dx_rad_per_m(),
            j_d_kg_m2=self.j_d_kg_m2(),
            m_eq_kg=self.m_eq_kg(),
            m_eq_eq4_kg=self.m_eq_eq4_kg(),
            load_force_n=self.load_force_n(),
        )

    def operating_points(self, count: int = 9) -> list[OperatingPoint]:
        lo, hi = self.lift_range_rad()
        return [self.operating_point(float(phi)) for phi in np.linspace(lo, hi, count)]
