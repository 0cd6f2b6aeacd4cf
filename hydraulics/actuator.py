"""The MuJoCo coupling: hydraulic states in ``MjData.act``, cylinder force through the bias.

The lift actuators are turned into user-dynamics actuators (see
:func:`hydraulic_actuator_spec`): the first one carries the circuit state as its activation
(``actdim`` = N_STATES), both get ``biastype="user"`` and zero gain. In ``mjcb_act_dyn`` the
circuit is advanced by one linearly-implicit step and ``act_dot`` is set to
(x_next - x) / dt, so MuJoCo's own Euler update of ``act`` lands exactly on that step; in
``mjcb_act_bias`` each cylinder receives its share of the net force at the current state.

MuJoCo's callbacks are process-global: one dispatcher serves every installed actuator and
finds it by the ``MjData`` it is called with. MuJoCo refuses to compile a model while act
callbacks are installed, so compile first, then install.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from hydraulics.circuit import (
    N_STATES,
    HydraulicParams,
    cylinder_force_kernel,
    step_constants,
    step_kernel,
)


def hydraulic_actuator_spec(spec: mujoco.MjSpec, actuator_names: Sequence[str]) -> None:
    """Turn force-controlled tendon actuators into the hydraulic pair (edits ``spec``)."""
    for i, name in enumerate(actuator_names):
        act = spec.actuator(name)
        act.gainprm[0] = 0.0
        act.biastype = mujoco.mjtBias.mjBIAS_USER
        if i == 0:
            act.dyntype = mujoco.mjtDyn.mjDYN_USER
            act.actdim = N_STATES


_REGISTRY: dict[int, weakref.ref] = {}


def _dispatch_dyn(m: mujoco.MjModel, d: mujoco.MjData, actuator_id: int) -> float:
    ref = _REGISTRY.get(id(d))
    actuator = ref() if ref is not None else None
    if actuator is not None and actuator_id == actuator.state_actuator_id:
        actuator.advance(d)
    return 0.0


def _dispatch_bias(m: mujoco.MjModel, d: mujoco.MjData, actuator_id: int) -> float:
    ref = _REGISTRY.get(id(d))
    actuator = ref() if ref is not None else None
    if actuator is None:
        return 0.0
    return actuator.force_per_cylinder_n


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
    ) -> None:
        self.model = model
        self.data = data
        self.params = params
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
        self.disp_cmd_m3 = 0.0
        self.dt_s = float(model.opt.timestep)
        self.force_n = 0.0
        self.force_per_cylinder_n = 0.0
        self._n_cyl = len(ids)
        self._last_time: float | None = None
        self._last_v = 0.0
        # Views into MjData (its buffers never move): the callback reads and writes through
        # these instead of asking the binding for a new array on every step.
        self._act = data.act[self.act_adr : self.act_adr + N_STATES]
        self._act_dot = data.act_dot[self.act_adr : self.act_adr + N_STATES]
        self._length = data.actuator_length
        self._velocity = data.actuator_velocity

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
        s0, s1, s2, s3, s4, s5 = self._act.tolist()
        c = step_constants(self.params)  # cached per parameter object
        self.force_n = cylinder_force_kernel(s1, s2, v, c)
        self.force_per_cylinder_n = self.force_n / self._n_cyl
        # The piston moves during the step; feed the circuit its mid-step position and
        # velocity (extrapolated from the last step) so the coupling is second order.
        t = d.time
        dt = self.dt_s
        last = self._last_time
        if last is not None and abs(t - last - dt) < 1e-12:
            v_mid = v + 0.5 * (v - self._last_v)
        else:
            v_mid = v
        self._last_time, self._last_v = t, v
        x_mid = x + 0.5 * dt * v_mid
        n0, n1, n2, n3, n4, n5 = step_kernel(
            s0, s1, s2, s3, s4, s5, float(self.disp_cmd_m3), x_mid, v_mid, dt, c
        )
        # MuJoCo's Euler update act + dt * act_dot then lands on the step (to rounding).
        ad = self._act_dot
        ad[0] = (n0 - s0) / dt
        ad[1] = (n1 - s1) / dt
        ad[2] = (n2 - s2) / dt
        ad[3] = (n3 - s3) / dt
        ad[4] = (n4 - s4) / dt
        ad[5] = (n5 - s5) / dt

    # -- installation -------------------------------------------------------------------------
    def install(self) -> HydraulicActuator:
        _REGISTRY[id(self.data)] = weakref.ref(self)
        mujoco.set_mjcb_act_dyn(_dispatch_dyn)
        mujoco.set_mjcb_act_bias(_dispatch_bias)
        return self

    def uninstall(self) -> None:
        _REGISTRY.pop(id(self.data), None)
        if not _REGISTRY:
            mujoco.set_mjcb_act_dyn(None)
            mujoco.set_mjcb_act_bias(None)

    def __enter__(self) -> HydraulicActuator:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.uninstall()
