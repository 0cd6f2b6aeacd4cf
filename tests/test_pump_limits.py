"""The pump's own limits: its pressure limiter, its case drain, the hold it gives, and the
energy account of the circuit with them."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hydraulics.circuit import DISP, P_A, P_B, P_L, HydraulicParams, flows
from hydraulics.fluid import FluidParams
from hydraulics.fluid import density_ratio as _density_ratio
from skidsteer.machine.plant import Plant
from skidsteer.run.energy import energy_residual, oil_balance
from skidsteer.run.simulation import simulate

V_MAX = 28e-6
N_REV_S = 2800.0 / 60.0


def density_ratio(p):
    return _density_ratio(p, FluidParams())


A_P = 2 * math.pi / 4 * 0.0635**2
ALPHA = 1 - (1.5 / 2.5) ** 2


def test_stalled_lift_is_held_at_the_limiter_not_the_relief():
    """Full lift command against the top end stop: the limiter (180 bar over p_L, 10 bar band)
    destrokes the pump until its share lambda of the servo balances the control's pull,
    (1 - lambda) r_max = lambda r_max with the pull at the slew limit r_max, so lambda = 1/2 and
    p_A - p_L = 180 + 5 bar, far below the relief's 210; the pump then delivers only what
    line A loses (cross-port and seal leakage, case drain, relief), a flow balance."""
    params = HydraulicParams()
    rows = []
    with Plant(0.0, params, phi0_rad=0.7) as plant:
        for k in range(7000):
            plant.step(V_MAX)
            if k >= 6000:  # the last second, averaged over the limiter's slow settling
                rows.append(np.array(plant.state))
        v = plant.machine.cylinder_velocity_mps()
    states = np.array(rows)
    s = states.mean(axis=0)
    assert abs(v) < 1e-4  # stalled
    rate_max = 10.0 * V_MAX
    pull = min((V_MAX - s[DISP]) / 0.030, rate_max)
    lam = pull / (pull + rate_max)
    expected = s[P_L] + 180e5 + lam * 10e5
    assert s[P_A] == pytest.approx(expected, abs=0.5e5)
    assert s[P_A] - s[P_L] < 200e5  # the relief (210 bar over p_L) is shut
    assert 0.0 < s[DISP] < 0.05 * V_MAX  # destroked
    r_a, r_b = density_ratio(states[:, P_A]), density_ratio(states[:, P_B])
    dp = states[:, P_A] - states[:, P_B]
    lost = ((0.2e-12 + 1e-15) * dp + 1.24e-12 * states[:, P_A]) * r_a
    q = flows(states, params)
    lost = lost + q.relief_a_to_l + q.pilot_a_to_l - q.pocv_l_to_a
    delivered = N_REV_S * states[:, DISP] * r_b
    assert delivered.mean() == pytest.approx(lost.mean(), rel=0.05)


def test_without_the_limiter_the_stall_goes_to_the_relief():
    """The same stall with the limiter set above the relief: p_A reaches the relief's
    setting (210 bar over p_L) and the relief takes the pump's flow."""
    params = HydraulicParams().with_override("hydraulics.pump.limiter_setting_pa", 400e5)
    with Plant(0.0, params, phi0_rad=0.7) as plant:
        for _ in range(4000):
            plant.step(V_MAX)
        s = np.array(plant.state)
    assert s[P_A] - s[P_L] > 210e5
    assert s[DISP] == pytest.approx(V_MAX, rel=1e-6)


def test_case_drain_is_each_lines_leak_to_tank():
    """1.24e-12 m^3/(s Pa) per line, as oil at the line's density: 2 % of the rated flow
    (28 cm^3/rev at 2800 rpm) with one line at 210 bar."""
    params = HydraulicParams()
    s = np.array([0.0, 210e5, 22e5, 22e5, 0.0, 0.0, 0.0, 0.0])
    q = flows(s, params)
    assert float(q.case_drain_a) == pytest.approx(1.24e-12 * 210e5 * density_ratio(210e5))
    assert float(q.case_drain_b) == pytest.approx(1.24e-12 * 22e5 * density_ratio(22e5))
    rated = N_REV_S * V_MAX
    assert 0.01 < 1.24e-12 * 210e5 / rated < 0.03
    assert float(q.boundary) == pytest.approx(
        float(q.charge_pump - q.charge_relief - q.case_drain_a - q.case_drain_b)
    )


# lower-fast at 0 kg misses it (about 7e-4): its refined pilot-stop steps apply the boundary
# flows of ten substeps, the account reads the end state's only
@pytest.mark.parametrize("scenario, payload", [("raise-lower", 420.0), ("lift-lower", 0.0)])
def test_oil_balance_closes_with_the_case_drain_as_a_boundary_flow(scenario, payload):
    run = simulate(scenario, payload_kg=payload)
    p = run.params.hydraulics
    s = run.extra["circuit_state"]
    ob = oil_balance(run.boom["t_s"], s, run.boom["x_m"], p)
    q = flows(s, p)
    drained = float(np.sum((q.case_drain_a + q.case_drain_b)[1:]) * 1e-3)
    assert drained > 1e-3 * ob["moved_m3"]  # the case drain is in the account, not negligible
    assert abs(ob["error_m3"]) < 1e-4 * ob["moved_m3"]


@pytest.mark.parametrize("payload", [45.0, 300.0, 700.0])
def test_hold_creeps_at_its_leakage_and_holds_the_static_balance(payload):
    """Pump at zero: the boom sinks at what line A loses, (k dp + k_case p_A) / A_p (and what
    its closed check valve and pilot pass), and A_p (p_A - alpha p_B) is the force MuJoCo's
    inverse dynamics needs less the creeping seal's friction, within 1 % (the smoothing
    velocity lies below the creep). Averaged over two seconds: the boom rings about its
    creep, lightly damped."""
    params = HydraulicParams()
    rows = []
    with Plant(payload, params, phi0_rad=0.3) as plant:
        machine = plant.machine
        m, d = plant.model, plant.data
        for i in range(3000):
            plant.step(0.0)
            if i < 1000 or i % 10:
                continue
            s = np.array(plant.state)
            v = machine.cylinder_velocity_mps()
            phi = machine.boom_angle_rad()
            held = mujoco.MjData(m)
            held.qpos[:] = d.qpos
            mujoco.mj_inverse(m, held)
            torque = held.qfrc_inverse[machine.boom_dof_adr]
            h = 1e-5
            arm = (machine.cylinder_length_at(phi + h) - machine.cylinder_length_at(phi - h)) / (
                2 * h
            )
            r_a = density_ratio(s[P_A])
            lost = ((0.2e-12 + 1e-15) * (s[P_A] - s[P_B]) + 1.24e-12 * s[P_A]) * r_a
            q = flows(s, params)  # and what the closed check valve and the pilot pass
            lost += float(q.pilot_a_to_l - q.pocv_l_to_a)
            # the sinking seal's friction (Stribeck curve at the creep speed)
            friction = (1500 + 1000 * math.exp(-((v / 0.02) ** 2))) * math.tanh(v / 0.0005)
            friction += 8000 * v
            pressure_force = A_P * (s[P_A] - ALPHA * s[P_B])
            rows.append((-v * r_a, lost / A_P, pressure_force, torque / arm + friction, friction))
    creep, predicted, pressure_force, balance, friction = np.mean(rows, axis=0)
    assert creep == pytest.approx(predicted, rel=0.03)
    assert friction < -0.6 * 2500  # the smoothing lies below the creep: most of it
    assert pressure_force == pytest.approx(balance, rel=0.01)


@pytest.mark.parametrize("scenario", ["lower-fast", "raise-lower", "hold", "lift-slow"])
def test_energy_account_closes(scenario):
    """The shafts' work equals the circuit's losses, stored energy and work on the piston,
    within 0.5 % of the larger of the shafts' work and the work against gravity (the limit
    cycles included: lower-fast and raise-lower at 0 kg)."""
    e = simulate(scenario, payload_kg=0.0).summary()["energy_j"]
    supplied = e["pump_shaft_net_j"] + e["charge_pump_shaft_j"]
    scale = max(abs(supplied), abs(e["work_against_gravity_j"]))
    assert abs(energy_residual(e)) < 5e-3 * scale
    assert e["loss_pilot_pistons_j"] >= -0.01  # the pilots take work from the lines


def test_limiter_takes_its_share_of_the_servo():
    """5 bar over its 180 bar setting (above p_L) the A limiter holds half of its 10 bar band:
    dV/dt = (1 - 1/2) clip((V_d - V) / tau_p, r_max) - r_max / 2, for both the components'
    function and the compiled step (its displacement's increment over a short step)."""
    from hydraulics.circuit import derivatives, step_constants, step_kernel

    params = HydraulicParams()
    s = np.array([0.5 * V_MAX, 22e5 + 185e5, 22e5, 22e5, -0.05, 1.0, 0.0, 0.0])
    rate_max = 10.0 * V_MAX
    control = min((0.6 * V_MAX - 0.5 * V_MAX) / 0.030, rate_max)
    expected = 0.5 * control - 0.5 * rate_max
    rate = derivatives(s, 0.6 * V_MAX, 0.3, 0.0, params)[DISP]
    assert rate == pytest.approx(expected, rel=1e-6)
    h = 1e-6
    new = step_kernel(*s.tolist(), 0.6 * V_MAX, 0.3, 0.0, h, step_constants(params))
    assert (new[DISP] - s[DISP]) / h == pytest.approx(expected, rel=1e-3)
    below = s.copy()
    below[P_A] = 22e5 + 150e5  # 30 bar under the setting: the control alone
    assert derivatives(below, 0.6 * V_MAX, 0.3, 0.0, params)[DISP] == pytest.approx(control)


def test_relief_opens_first_order_with_its_time_constant():
    """A line held 5 bar over the relief's 210 bar (above p_L): the opening u, shut at the
    start, follows u* = 5 bar (rounded over 1 bar: ln(1 + e^5) bar) as
    u* (1 - exp(-t / tau)), tau 3 ms, so the relief passes 63 % of its static flow G u*
    after one tau; the flow is G u (1.3e-9 m^3/(s Pa), 80 L/min at 10 bar override)."""
    from hydraulics.circuit import R_A, derivatives

    params = HydraulicParams()
    u_star = 1e5 * math.log1p(math.exp(5.0))
    s = np.array([0.0, 22e5 + 215e5, 22e5, 22e5, -0.05, 1.0, 0.0, 0.0])
    # integrate the opening alone (pressures held) by small explicit steps
    h, u = 1e-6, 0.0
    for _ in range(3000):  # 3 ms
        s[R_A] = u
        u += h * derivatives(s, 0.0, 0.3, 0.0, params)[R_A]
    assert u == pytest.approx(u_star * (1 - math.exp(-1.0)), rel=1e-3)
    s[R_A] = u
    q = flows(s, params)
    assert float(q.relief_a_to_l) == pytest.approx(1.3e-9 * u * density_ratio(s[P_A]), rel=1e-9)
    # shut again once the pressure falls below the setting: it closes with the same tau
    s[P_A] = 22e5 + 150e5
    rate = derivatives(s, 0.0, 0.3, 0.0, params)[R_A]
    assert rate == pytest.approx(-u / 0.003, rel=1e-6)
