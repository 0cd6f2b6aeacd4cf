"""The coupled plant: the loader model with its lift cylinders driven by the hydraulic circuit."""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hydraulics.actuator import HydraulicActuator, hydraulic_actuator_spec
from hydraulics.circuit import HydraulicParams, holding_pressure_a, initial_state
from skidsteer.machine.multibody import LIFT_TENDONS, Machine, compile_spec, payload_spec

if TYPE_CHECKING:
    from observer.linear_model import LinearisationPoint

DEFAULT_TIMESTEP_S = 1e-3


def holding_state(params: HydraulicParams, load_force_n: float | np.ndarray) -> np.ndarray:
    """The circuit at rest under ``load_force_n``: zero displacement, the charge line at its
    relief setting, the holding pressure in A and the check valves where they settle (loads
    (M,) give M states at once, (M, N_STATES))."""
    p_l = params.charge.relief_setting_pa
    return initial_state(params, holding_pressure_a(load_force_n, p_l, params), p_l)


def plant_spec(payload_kg: float, timestep_s: float = DEFAULT_TIMESTEP_S) -> mujoco.MjSpec:
    """The Plant's model as an MjSpec: the loader with ``payload_kg``, ``timestep_s`` and the
    lift actuators turned into the hydraulic pair."""
    spec = payload_spec(payload_kg)
    spec.option.timestep = timestep_s
    hydraulic_actuator_spec(spec, LIFT_TENDONS)
    return spec


def plant_mjcf_xml(payload_kg: float, timestep_s: float = DEFAULT_TIMESTEP_S) -> str:
    """The MJCF a run at ``payload_kg`` and ``timestep_s`` simulates (saved with its recording)."""
    spec = plant_spec(payload_kg, timestep_s)
    compile_spec(spec)  # to_xml writes a compiled spec
    return spec.to_xml()


class Plant:
    """Machine (multibody) + hydraulic actuator, posed and at rest, ready to step.

    Use as a context manager (or call ``install``/``uninstall``): MuJoCo's act callbacks are
    process-global. ``native=True`` runs the compiled callback (hydraulics.native).
    """

    def __init__(
        self,
        payload_kg: float,
        params: HydraulicParams | None = None,
        *,
        timestep_s: float = DEFAULT_TIMESTEP_S,
        phi0_rad: float | None = None,
        native: bool = False,
    ) -> None:
        self.params = params if params is not None else HydraulicParams()
        spec = plant_spec(payload_kg, timestep_s)
        self.spec = spec
        model = compile_spec(spec)
        self.machine = Machine(payload_kg, model=model)
        if abs(self.machine.stroke_m - self.params.cylinder.stroke_m) > 1e-3:
            raise ValueError(
                f"hydraulics.cylinder.stroke_m={self.params.cylinder.stroke_m!r} does not match "
                f"the model's tendon range {self.machine.stroke_m:.4f} m (models/skidsteer.xml)"
            )
        self.model, self.data = model, self.machine.data
        self.actuator = HydraulicActuator(
            model,
            self.data,
            self.params,
            LIFT_TENDONS,
            self.machine.retracted_length_m,
            native=native,
        )
        lo, hi = self.machine.lift_range_rad()
        self.lift_range_rad = (lo, hi)
        self.rest(lo + 0.02 if phi0_rad is None else phi0_rad)

    def rest(self, phi_rad: float) -> None:
        """Pose the boom at ``phi_rad`` with the circuit holding it (zero displacement)."""
        m = self.machine
        m.pose(phi_rad)
        self.actuator.set_state(holding_state(self.params, m.load_force_n()))
        self.data.time = 0.0

    def install(self) -> Plant:
        self.actuator.install()
        mujoco.mj_forward(self.model, self.data)
        return self

    def uninstall(self) -> None:
        self.actuator.uninstall()

    def __enter__(self) -> Plant:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.uninstall()

    def step(self, disp_cmd_m3: float) -> None:
        self.actuator.disp_cmd_m3 = disp_cmd_m3
        mujoco.mj_step(self.model, self.data)

    @property
    def state(self) -> np.ndarray:
        return self.actuator.state


def step_window(
    payload_kg: float,
    phi0_rad: float,
    disp_fraction: float,
    step_fraction: float,
    settle_steps: int,
    window_steps: int,
    params: HydraulicParams | None = None,
) -> dict[str, np.ndarray]:
    """A step test on the multibody truth: lift steadily at ``disp_fraction`` of V_max for
    ``settle_steps``, then hold V_d ``step_fraction`` higher for ``window_steps`` (timestep
    steps); the window's dp, boom angle, velocity, extension and charge pressure. A run with
    ``step_fraction`` 0 from the same start is its baseline."""
    from hydraulics.circuit import P_A, P_B, P_L

    params = params or HydraulicParams()
    v_max = params.pump.displacement_max_m3
    out: dict[str, list[float]] = {k: [] for k in ("dp", "phi", "v", "x", "p_l")}
    with Plant(payload_kg, params, phi0_rad=phi0_rad, native=True) as plant:
        for _ in range(settle_steps):
            plant.step(disp_fraction * v_max)
        for _ in range(window_steps):
            plant.step((disp_fraction + step_fraction) * v_max)
            s = plant.state
            out["dp"].append(s[P_A] - s[P_B])
            out["phi"].append(plant.machine.boom_angle_rad())
            out["v"].append(plant.machine.cylinder_velocity_mps())
            out["x"].append(plant.machine.extension_m())
            out["p_l"].append(s[P_L])
    return {k: np.asarray(v) for k, v in out.items()}


def window_point(window: dict[str, np.ndarray], payload_kg: float) -> LinearisationPoint:
    """The operating point of a :func:`step_window` at its middle sample: the machine's m_eq
    and load at that boom angle, and the window's velocity and extension there."""
    from observer.linear_model import LinearisationPoint

    mid = len(window["phi"]) // 2
    phi = float(window["phi"][mid])
    op = Machine(payload_kg).operating_point(phi)
    return LinearisationPoint(
        m_eq_kg=op.m_eq_kg,
        load_force_n=op.load_force_n,
        velocity_mps=float(window["v"][mid]),
        phi_rad=phi,
        payload_kg=payload_kg,
        extension_m=float(window["x"][mid]),
    )
