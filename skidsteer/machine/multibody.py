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
FRAME_SURGE_JOINT = "frame_surge"
FRAME_HEAVE_JOINT = "frame_heave"
FRAME_PITCH_JOINT = "frame_pitch"
#: The tyres (tendon and actuator of each): front left, front right, rear left, rear right.
TYRES = ("tyre_fl", "tyre_fr", "tyre_rl", "tyre_rr")
FRAME_JOINTS = (FRAME_SURGE_JOINT, FRAME_HEAVE_JOINT, FRAME_PITCH_JOINT)
BOOM_JOINT = "boom_pivot"
TILT_JOINT = "bucket_tilt"
TILT_ACTUATOR = "bucket_tilt"


def model_parameters(model: mujoco.MjModel | None = None) -> list[Any]:
    """The frame's and tyres' data as the MJCF sets them (read from the compiled model), each
    with its unit, source and allowed range: rows of ``skidsteer params`` (``model.*``; fixed
    in models/skidsteer.xml, not ``--set``)."""
    from hydraulics.parameters import ParameterRow

    m = model if model is not None else load_model(0.0)
    frame = m.body("frame").id
    tyre = m.actuator(TYRES[0]).id
    surge = m.joint(FRAME_SURGE_JOINT).id
    front = tyre_coefficients(m, int(m.actuator_trnid[tyre, 0]))[1]
    rear = tyre_coefficients(m, int(m.actuator_trnid[m.actuator(TYRES[2]).id, 0]))[1]
    wheel = m.geom("wheel_fl").id
    empty = float(m.body_subtreemass[frame]) - float(m.body_mass[m.body("payload").id])
    rows = [
        (
            "frame_mass_kg",
            float(m.body_mass[frame]),
            "kg",
            "assumed: a Bobcat S185-class operating weight of about 2.7 t less the boom (280 kg) "
            "and bucket (180 kg)",
            "1500-3000",
        ),
        (
            "machine_mass_empty_kg",
            empty,
            "kg",
            "derived: frame + boom + bucket (S185 class: about 2.7 t operating weight)",
            "2000-3500",
        ),
        (
            "frame_com_x_m",
            float(m.body_ipos[frame, 0]),
            "m",
            "assumed, typical: the empty machine carries about 70 % on its rear axle, bucket "
            "lowered (here 71 %); the tipping load at full reach (phi = 0) is then 1823 kg, "
            "above the model's 1680 kg (ISO 14397-1: twice the ROC)",
            "-0.60 to -0.35",
        ),
        (
            "frame_com_z_m",
            float(m.body_ipos[frame, 2]),
            "m",
            "assumed, typical (engine and chassis low in the frame)",
            "0.4-0.9",
        ),
        (
            "frame_inertia_yy_kg_m2",
            float(m.body_inertia[frame, 1]),
            "kg m^2",
            "assumed: solid box 2.1 x 1.24 x 0.9 m of the frame's mass",
            "600-1500",
        ),
        (
            "front_axle_x_m",
            front,
            "m",
            "assumed, typical: wheelbase 1.15 m (S185 class about 1.0-1.2 m)",
            "0.3-0.7",
        ),
        ("rear_axle_x_m", rear, "m", "assumed, typical (see front_axle_x_m)", "-0.8 to -0.5"),
        (
            "tyre_radius_m",
            float(m.geom_size[wheel, 0]),
            "m",
            "10-16.5 skid-steer tyre: overall diameter about 0.78 m (31 in); the pitch axis is at "
            "axle height",
            "0.36-0.42",
        ),
        (
            "tyre_stiffness_n_per_m",
            float(-m.actuator_biasprm[tyre, 1]),
            "N/m",
            "assumed, typical: vertical stiffness of a 10-16.5 / 12-16.5 tyre at working pressure, "
            "one tyre",
            "4e5-8e5",
        ),
        (
            "tyre_damping_n_s_per_m",
            float(-m.actuator_biasprm[tyre, 2]),
            "N s/m",
            "derived: damping ratio 0.1 (assumed, typical of a pneumatic tyre) at the empty "
            "machine's corner mass 680 kg, 2 * 0.1 * sqrt(6e5 * 680)",
            "2e3-8e3",
        ),
        (
            "surge_stiffness_n_per_m",
            float(m.jnt_stiffness[surge]),
            "N/m",
            "assumed: the four parked tyres' longitudinal stiffness in parallel, each as its "
            "vertical one",
            "1e6-4e6",
        ),
        (
            "surge_damping_n_s_per_m",
            float(m.dof_damping[m.jnt_dofadr[surge]]),
            "N s/m",
            "derived: damping ratio 0.1 at 2720 kg on the surge stiffness",
            "5e3-4e4",
        ),
    ]
    return [ParameterRow(f"model.{n}", v, u, src, rng, "") for n, v, u, src, rng in rows]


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


SETTLE_ITERATIONS = 6  # Newton steps of the frame's rest (the residual is 1e-9 N after 3)
SETTLE_STEP = 1e-6  # finite-difference step of the frame's rest Jacobian (m, rad)
SETTLE_TOLERANCE_N = 1e-3  # the rest's residual force (N, N m): 1e-8 of the weight
SETTLE_START_M = -0.02  # heave the Newton steps start from: every tyre deflected (smooth)


def settle_frame(m: mujoco.MjModel, d: mujoco.MjData, heave: Any, pitch: Any) -> None:
    """Put the frame(s) at rest on the tyres: heave and pitch where the tyre forces balance
    the whole machine's weight and its moment, at zero velocity (a fixed number of Newton
    steps, so the same bits every time). ``heave``/``pitch`` are the joints' qpos (= dof)
    addresses, one machine's ints or a fleet's arrays (machines are independent, so one
    perturbation of all gives each its own Jacobian column).

    The residual is the frame DOFs' generalised force at rest, tyres + passive - bias
    (gravity): internal forces (the cylinders, the tilt servo) do not enter it, so it is the
    static balance of the machine as one rigid body, whatever holds the boom.
    """
    dofs = (np.atleast_1d(heave), np.atleast_1d(pitch))
    d.qpos[dofs[0]] = SETTLE_START_M

    def residual() -> np.ndarray:
        mujoco.mj_forward(m, d)
        f = d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias
        return np.stack([f[dofs[0]], f[dofs[1]]], axis=-1)  # (M, 2)

    for _ in range(SETTLE_ITERATIONS):
        r0 = residual()
        jac = np.empty(r0.shape + (2,))
        for j, dof in enumerate(dofs):
            d.qpos[dof] += SETTLE_STEP
            jac[:, :, j] = (residual() - r0) / SETTLE_STEP
            d.qpos[dof] -= SETTLE_STEP
        step = np.linalg.solve(jac, -r0[..., None])[..., 0]
        d.qpos[dofs[0]] += step[:, 0]
        d.qpos[dofs[1]] += step[:, 1]
    r = residual()
    if not np.all(np.abs(r) < SETTLE_TOLERANCE_N):
        raise ValueError(
            "the frame finds no rest on its four tyres (a wheel off the ground: the payload "
            f"tips the machine at this reach); residual {np.abs(r).max():.3g} N"
        )


def tyre_coefficients(m: mujoco.MjModel, tendon: int) -> tuple[float, float]:
    """A tyre tendon's (heave, pitch) coefficients: its length is heave_coef * heave +
    pitch_coef * pitch (m), pitch_coef being the tyre's x from the pitch axis."""
    adr, num = int(m.tendon_adr[tendon]), int(m.tendon_num[tendon])
    coef = {
        m.joint(int(m.wrap_objid[w])).name.split("/")[-1]: float(m.wrap_prm[w])
        for w in range(adr, adr + num)
    }
    return coef[FRAME_HEAVE_JOINT], coef[FRAME_PITCH_JOINT]


def tyre_force_n(
    length_m: np.ndarray | float,
    velocity_mps: np.ndarray | float,
    biasprm: np.ndarray,
    forcerange: np.ndarray,
) -> np.ndarray:
    """A tyre's ground force from its tendon's length and velocity: the tyre actuator's own
    law, force = biasprm[0] + biasprm[1] L + biasprm[2] dL/dt = -k L - c dL/dt, clamped to its
    forcerange [0, ...] (a tyre pushes, never pulls: 0 is a wheel off the ground)."""
    force = biasprm[0] + biasprm[1] * np.asarray(length_m) + biasprm[2] * np.asarray(velocity_mps)
    return np.clip(force, forcerange[0], forcerange[1])


def rest_pose(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    phi_rad: float,
    boom_qpos: Any,
    tilt_qpos: Any,
    tilt_dof: Any,
    tilt_actuator: Any,
    tilt_kp: float,
    heave_qpos: Any,
    pitch_qpos: Any,
) -> None:
    """Boom(s) at ``phi_rad`` at rest, the bucket held rigid and gravity-balanced, the frame
    settled on its tyres; the addresses are one machine's ints or a fleet's index arrays
    (the same arithmetic).

    The tilt servo stands for the locked tilt cylinder: its reference is set so that it
    carries the bucket's gravity at zero error, so the bucket sits exactly at its hinge angle
    and moves rigidly with the boom (the premise of Eq. 4). The frame settles first (the
    bucket's gravity on its hinge depends on the frame's pitch).
    """
    d.qpos[:] = 0.0
    d.qvel[:] = 0.0
    d.qpos[boom_qpos] = phi_rad
    d.ctrl[:] = 0.0
    settle_frame(m, d, heave_qpos, pitch_qpos)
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
        self.frame_qpos_adr = [int(m.joint(j).qposadr[0]) for j in FRAME_JOINTS]
        self.frame_dof_adr = [int(m.joint(j).dofadr[0]) for j in FRAME_JOINTS]
        self.tyre_actuator_ids = [int(m.actuator(n).id) for n in TYRES]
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
            self.frame_qpos_adr[1],
            self.frame_qpos_adr[2],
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

    def m_eq_kg(self, frame_held: bool = True) -> float:
        """m_eq = 1 / (L M^-1 L^T) from MuJoCo's mass matrix and actuator moment.

        The bucket is held rigid, so the tilt DOF is removed from M (its row is a constraint).
        ``frame_held`` (the default, Eq. 4's model and the observer's operating point) removes
        the frame's DOFs too: with the boom DOF alone this is M_boom / (dx/dphi)^2. With the
        frame free the mass the cylinder sees is smaller (the frame recoils on its tyres).
        """
        m, d = self.model, self.data
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        drop = {self.tilt_dof_adr, *(self.frame_dof_adr if frame_held else ())}
        keep = [i for i in range(m.nv) if i not in drop]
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

    def frame_heave_m(self) -> float:
        """The frame's heave from the undeflected tyres (up > 0)."""
        return float(self.data.qpos[self.frame_qpos_adr[1]])

    def frame_pitch_rad(self) -> float:
        """The frame's pitch (nose up > 0)."""
        return float(self.data.qpos[self.frame_qpos_adr[2]])

    def tyre_forces_n(self) -> np.ndarray:
        """Each tyre's vertical ground force (TYRES order), pushing the frame up, >= 0."""
        return self.data.actuator_force[self.tyre_actuator_ids].copy()

    def tyre_stiffness_n_per_m(self) -> float:
        return float(-self.model.actuator_biasprm[self.tyre_actuator_ids[0], 1])

    def tyre_damping_n_s_per_m(self) -> float:
        return float(-self.model.actuator_biasprm[self.tyre_actuator_ids[0], 2])

    def operating_point(self, phi_rad: float) -> OperatingPoint:
        self.pose(phi_rad)
        return OperatingPoint(
            phi_rad=float(phi_rad),
            # the tendon length is taken in world coordinates (the frame moves): at a stop it
            # can land 1e-16 m outside the stroke
            extension_m=min(max(self.extension_m(), 0.0), self.stroke_m),
            dphi_dx_rad_per_m=self.dphi_dx_rad_per_m(),
            j_d_kg_m2=self.j_d_kg_m2(),
            m_eq_kg=self.m_eq_kg(),
            m_eq_eq4_kg=self.m_eq_eq4_kg(),
            load_force_n=self.load_force_n(),
        )

    def operating_points(self, count: int = 9) -> list[OperatingPoint]:
        lo, hi = self.lift_range_rad()
        return [self.operating_point(float(phi)) for phi in np.linspace(lo, hi, count)]
