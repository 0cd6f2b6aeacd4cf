"""Physics against expectations computed here from primary data (diameters, speeds, gains,
orifice laws, MuJoCo's own inverse dynamics), never from a derived attribute of the code under
test: a wrong coefficient in the code cannot also be in the expectation."""

import math

import mujoco
import numpy as np
import pytest

from hydraulics.circuit import P_A, P_B, HydraulicParams
from hydraulics.friction import friction_force
from observer.predictive import ObserverParams, design, make_observer_kernels, observer_gains
from skidsteer.machine.plant import Plant
from skidsteer.run.energy import energy_balance

# The machine's data sheet (DESIGN section 5): 2 x 63.5/38.1 mm cylinders, 2800 rpm.
BORE_M, ROD_M, CYLINDERS = 0.0635, 0.0381, 2
A_P = CYLINDERS * math.pi / 4 * BORE_M**2
ALPHA = 1.0 - (ROD_M / BORE_M) ** 2
N_REV_S = 2800.0 / 60.0
V_MAX = 28e-6
# The oil: 1.2 GPa liquid, 0.5 % air at atmosphere (Simscape's isothermal liquid, n = 1).
K_L, AIR, P_ATM, RHO = 1.2e9, 0.005, 1.013e5, 870.0


def density_ratio(p):
    return (1 + AIR) / (math.exp(-p / K_L) + AIR * P_ATM / (p + P_ATM))


def test_area_ratio_and_piston_area_from_the_diameters():
    cyl = HydraulicParams().cylinder
    assert cyl.piston_area_m2 == pytest.approx(6.334e-3, rel=1e-3)
    assert cyl.area_ratio == pytest.approx(0.64, rel=1e-9)  # (1 - (1.5 in / 2.5 in)^2)
    assert cyl.piston_area_m2 == pytest.approx(A_P, rel=1e-12)
    assert cyl.area_ratio == pytest.approx(ALPHA, rel=1e-12)


@pytest.mark.parametrize(
    "quadrant, payload, fraction, phi0, overrides",
    [
        ("I", 500.0, 0.5, -0.3, {}),
        ("IV", 500.0, -0.5, 0.7, {}),
        ("III", 0.0, -0.5, 0.7, {"hydraulics.friction.viscous_n_s_m": 150000.0}),
    ],
)
def test_eq1_velocity_from_the_data_sheet(quadrant, payload, fraction, phi0, overrides):
    """Eq. 1 with n, V and the diameters: v = Q_A / A_p in I and IV, Q_B / (alpha A_p) in III,
    Q the pump's n V of its inlet's mixture as volume in the chamber it fills (r_in / r_out,
    the closed-form density), less the cross-port and seal leakage (0.2e-12 + 1e-15
    m^3/(s Pa)), the case drain of the chamber it counts (1.24e-12 m^3/(s Pa) x p) and what
    that chamber takes up by compression."""
    params = HydraulicParams()
    for k, v in overrides.items():
        params = params.with_override(k, v)
    disp = fraction * V_MAX
    with Plant(payload, params, phi0_rad=phi0) as plant:
        for k in range(800):
            plant.step(disp * (k + 1) / 800)
        for _ in range(1200):
            plant.step(disp)
        rows = []
        for _ in range(400):
            plant.step(disp)
            s = np.array(plant.state)
            x = plant.actuator.piston(plant.data)[0]
            rows.append((plant.machine.cylinder_velocity_mps(), s[P_A], s[P_B], x))
    v, p_a, p_b, x = (np.mean(c) for c in zip(*rows))
    # what a chamber takes up by compression while its pressure drifts (the load changes with
    # the boom's angle, the lightly damped boom rings): V dp/dt / K_eff, K_eff = r / (dr/dp)
    t = 1e-3 * np.arange(len(rows))
    rate_a, rate_b = (np.polyfit(t, [r[i] for r in rows], 1)[0] for i in (1, 2))

    def k_eff(p):
        return density_ratio(p) * 2.0 / (density_ratio(p + 1.0) - density_ratio(p - 1.0))

    base = 1.0e-3 + 0.05e-3  # line and dead volume per side
    taken_a = (base + A_P * x) * rate_a / k_eff(p_a)
    taken_b = (base + ALPHA * A_P * (0.63 - x)) * rate_b / k_eff(p_b)
    dp = p_a - p_b
    assert {"I": dp > 0, "IV": dp > 0, "III": dp < 0}[quadrant]  # the quadrant reached
    r_a, r_b = density_ratio(p_a), density_ratio(p_b)
    k, k_case = 0.2e-12 + 1e-15, 1.24e-12
    if quadrant == "I":  # B -> A: the cap side fills, v = Q_A / A_p
        expected = (N_REV_S * disp * r_b / r_a - k * dp - k_case * p_a - taken_a) / A_P
    elif quadrant == "IV":  # A -> B, the cap side empties into the pump: v = Q_A / A_p
        expected = (N_REV_S * disp - k * dp - k_case * p_a - taken_a) / A_P
    else:  # III: the pump fills the rod side from A: v = Q_B / (alpha A_p)
        expected = (N_REV_S * disp * r_a / r_b - k * dp + k_case * p_b + taken_b) / (ALPHA * A_P)
    assert v == pytest.approx(expected, rel=0.005), quadrant


@pytest.mark.parametrize("payload", [0.0, 840.0])
def test_holding_pressure_against_mujocos_inverse_dynamics(payload):
    """Sealed, without Coulomb friction, at rest (averaged over its ringing): A_p (p_A -
    alpha p_B) equals the cylinder force MuJoCo's inverse dynamics needs to hold the boom
    (the boom joint's torque over the cylinder's moment arm, the arm by a central difference
    of the tendon length)."""
    params = HydraulicParams()
    # sealed, and without the seal's Coulomb part: a sticking seal may hold any force within
    # its breakaway band, the statics alone are checked here
    for name in (
        "pump.cross_port_leakage_m3_s_pa",
        "pump.case_drain_m3_s_pa",
        "cylinder.internal_leakage_m3_s_pa",
        "friction.coulomb_n",
        "friction.breakaway_n",
    ):
        params = params.with_override(f"hydraulics.{name}", 0.0)
    with Plant(payload, params, phi0_rad=0.3) as plant:
        states = []
        for i in range(3000):  # only the viscous seal damps the boom's ringing: averaged
            plant.step(0.0)
            if i >= 1000:
                states.append(np.array(plant.state))
        s = np.mean(states, axis=0)
        m, d = plant.model, plant.data
        machine = plant.machine
        phi = machine.boom_angle_rad()
        held = mujoco.MjData(m)
        held.qpos[:] = d.qpos
        held.qvel[:] = 0.0
        held.qacc[:] = 0.0
        mujoco.mj_inverse(m, held)
        torque = held.qfrc_inverse[machine.boom_dof_adr]
        h = 1e-5
        arm = (machine.cylinder_length_at(phi + h) - machine.cylinder_length_at(phi - h)) / (2 * h)
        force = torque / arm
    assert A_P * (s[P_A] - ALPHA * s[P_B]) == pytest.approx(force, rel=0.005)  # measured 0.1 %


def _phi(p):
    """The oil's flow work at p, integral of dp / r (the mixture's closed form)."""
    return (K_L * -math.expm1(-p / K_L) + AIR * P_ATM * math.log1p(p / P_ATM)) / (1 + AIR)


def test_check_valve_flow_and_its_energy_on_a_hand_built_history():
    """One second of the L -> A check valve wide open (p_L 5 bar above p_A): its flow is the
    orifice law of the data (10 mm seat, lift d/4, C_d 0.65, laminar below 0.2 bar) and the
    energy balance's check-valve loss is that oil times the fall of its flow work
    phi(p) = [K (1 - exp(-p/K)) + alpha_g p_atm ln(1 + p/p_atm)] / (1 + alpha_g)."""
    params = HydraulicParams()
    t = np.linspace(0.0, 1.0, 1001)
    state = np.zeros((t.size, 8))
    state[:, 1] = 17e5  # p_A
    state[:, 2] = 22e5  # p_B
    state[:, 3] = 22e5  # p_L
    state[:, 4:6] = -0.1  # pilot pistons retracted, the reliefs shut
    zero = np.zeros(t.size)
    e = energy_balance(t, state, zero, zero, params)
    dp = 5e5
    k = 0.65 * math.pi * 0.010**2 * 0.25 * math.sqrt(2 / RHO)
    q = k * dp / (dp * dp + 0.2e5**2) ** 0.25 * density_ratio(22e5)
    assert e["loss_check_valves_j"] == pytest.approx(q * (_phi(22e5) - _phi(17e5)), rel=1e-3)
    assert abs(e["loss_relief_valves_j"]) < 1e-9  # the reliefs stay shut


def test_pi_load_estimator_response_to_a_known_force_error():
    """Eq. 21-23 with the model's own prediction zeroed: a constant pressure error gives
    F~ = A_p e_A - alpha A_p e_B every sample, and F^(k+1) = Kp F~ + KI T (sum F~ - F~ / 2)."""
    obs = ObserverParams()
    kp, ki, T = 0.5, 10.0, 0.005  # DESIGN section 6, and the paper's 5 ms sample
    assert (obs.load_kp, obs.load_ki_per_s, obs.sample_time_s) == (kp, ki, T)
    step, *_ = make_observer_kernels(math.tanh)
    k = [0.0] * 64  # no model: C x_hat = 0, so the error is the measurement itself
    gains = (A_P, -ALPHA * A_P, kp, ki, T, 0.0, 1e-3, False, -math.inf, math.inf) + (
        -math.inf,
        math.inf,
        math.inf,  # no relief opening
    )
    e_a, e_b = 3e5, 1e5
    f_err = A_P * e_a - ALPHA * A_P * e_b
    integral = 0.0
    for j in range(1, 6):
        *_, integral, f_hat = step(
            0.0, 0.0, 0.0, 0.0, integral, 0.0, e_a, e_b, 0.0, k, gains, math.nan
        )
        assert integral == pytest.approx(j * f_err, rel=1e-12)
        assert f_hat == pytest.approx(kp * f_err + ki * T * (j * f_err - f_err / 2), rel=1e-12)


def test_observer_gains_are_eq22_of_the_data_sheet():
    """C_d = (0, A_p, -alpha A_p) (Eq. 22) and the PI gains, from the diameters and DESIGN."""
    gains = observer_gains(HydraulicParams(), ObserverParams())
    assert gains[0] == pytest.approx(A_P, rel=1e-12)
    assert gains[1] == pytest.approx(-ALPHA * A_P, rel=1e-12)
    assert gains[2:5] == (0.5, 10.0, 0.005)


@pytest.mark.parametrize("v", [-0.3, -0.02, 0.0, 0.004, 0.05, 0.25])
def test_seal_friction_at_chosen_velocities(v):
    """Coulomb 1.5 kN, breakaway 2.5 kN at Stribeck 0.02 m/s, tanh over 5 mm/s, 8 kN s/m."""
    expected = (1500 + 1000 * math.exp(-((v / 0.02) ** 2))) * math.tanh(v / 0.0005) + 8000 * v
    fr = HydraulicParams().friction
    assert float(friction_force(v, 50e5, 22e5, fr)) == pytest.approx(expected, abs=1e-9)


def test_eq20_prediction_is_repeated_application_of_a_and_b():
    """x(k+n) = A^(n-1) x^(k+1) + sum A^(n-i-1) B u(k+i), load held: the precomputed predictor
    against stepping Eq. 17 n - 1 times by hand."""
    obs = ObserverParams()
    d = design(HydraulicParams(), obs, 14.8e3)
    n = obs.horizon_n
    rng = np.random.default_rng(3)
    x_next = rng.normal(size=4) * np.array([1e-5, 0.1, 1e6, 1e6])
    u = rng.normal(size=n - 1) * 1e-5  # V_d(k+1) .. V_d(k+n-1)
    load = 2e4
    x = x_next.copy()
    for i in range(n - 1):
        x = d.A @ x + d.B @ np.array([u[i], load])
    predicted = d.predictor @ np.concatenate([x_next, u, [load]])
    np.testing.assert_allclose(predicted, x, rtol=1e-9, atol=1e-12)


def test_every_energy_term_on_a_hand_built_history():
    """Two seconds, four phases of 0.5 s, each term by hand: shaft n V dp per quadrant, the
    cross-port and seal leakage 0.2e-12 + 1e-15 m^3/(s Pa) and the case drain 1.24e-12 per
    line, each its oil times the fall of its flow work phi, the charge pump 12.6 cm^3/rev at
    p_L and its relief's discharge (6.7e-9 m^3/(s Pa) above 22 bar, rounded over 0.3 bar), the A
    relief in phase I, seal friction F v and the work against gravity F_L v (the check valves: the
    test above)."""
    params = HydraulicParams()
    t = np.linspace(0.0, 2.0, 2001)
    phase = np.minimum((t / 0.5).astype(int), 3)
    V = np.array([14e-6, 14e-6, -14e-6, -14e-6])[phase]  # I, II, III, IV by the dp signs
    dp = np.array([217e5, -20e5, -30e5, 40e5])[phase]  # in I p_A opens its relief (240 bar)
    state = np.zeros((t.size, 8))
    state[:, 0] = V
    state[:, 2] = np.array([23e5, 43e5, 53e5, 23e5])[phase]  # p_B
    state[:, 1] = state[:, 2] + dp  # p_A
    state[:, 3] = 23e5  # p_L, 1 bar above the charge relief's setting
    state[:, 4:6] = -0.1
    # the reliefs open where their pressure asks (210 bar over p_L, rounded over 1 bar)
    for col, line in ((6, 1), (7, 2)):
        over = (state[:, line] - 23e5 - 210e5) / 1e5
        state[:, col] = 1e5 * np.logaddexp(0.0, over)
    v = np.array([0.1, 0.1, -0.2, -0.2])[phase]
    load = np.full(t.size, 15e3)
    e = energy_balance(t, state, v, load, params)
    n = N_REV_S
    by_phase = [n * 14e-6 * 217e5, -n * 14e-6 * 20e5, n * 14e-6 * 30e5, -n * 14e-6 * 40e5]
    for name, power in zip(("I", "II", "III", "IV"), by_phase, strict=True):
        assert e[f"pump_shaft_quadrant_{name}_j"] == pytest.approx(0.5 * power, rel=2e-3), name
    assert e["recovered_motoring_j"] == pytest.approx(-0.5 * (by_phase[1] + by_phase[3]), 2e-3)
    p_bs = (23e5, 43e5, 53e5, 23e5)
    leak = case = 0.0
    for d, pb in zip((217e5, -20e5, -30e5, 40e5), p_bs, strict=True):
        pa = pb + d
        leak += (0.2e-12 + 1e-15) * d * density_ratio(max(pa, pb)) * (_phi(pa) - _phi(pb))
        case += 1.24e-12 * sum(p * density_ratio(p) * _phi(p) for p in (pa, pb))
    assert e["loss_leakage_j"] == pytest.approx(0.5 * leak, rel=2e-3)
    assert e["loss_case_drain_j"] == pytest.approx(0.5 * case, rel=2e-3)
    assert e["charge_pump_shaft_j"] == pytest.approx(2.0 * n * 12.6e-6 * 23e5, rel=1e-9)
    over = 0.3e5 * math.log1p(math.exp(1e5 / 0.3e5))  # the rounded 1 bar of override
    relief = 6.7e-9 * over * density_ratio(23e5)
    assert e["loss_charge_relief_j"] == pytest.approx(2.0 * relief * _phi(23e5), rel=1e-3)
    f = [
        (1500 + 1000 * math.exp(-((s / 0.02) ** 2))) * math.tanh(s / 0.0005) + 8000 * s
        for s in (0.1, -0.2)
    ]
    assert e["loss_seal_friction_j"] == pytest.approx(f[0] * 0.1 * 1.0 + f[1] * -0.2 * 1.0, 2e-3)
    assert e["work_against_gravity_j"] == pytest.approx(15e3 * (0.1 - 0.2) * 1.0, rel=2e-3)
    # the A relief (210 bar, 80 L/min at 10 bar override, rounded over 1 bar) in phase I
    relief_a = 1.3e-9 * 1e5 * math.log1p(math.exp((240e5 - 23e5 - 210e5) / 1e5))
    expected = 0.5 * relief_a * density_ratio(240e5) * (_phi(240e5) - _phi(23e5))
    assert e["loss_relief_valves_j"] == pytest.approx(expected, rel=2e-3)


def test_pilot_piston_travels_at_its_damping_orifices_flow():
    """A free pilot piston (short of the poppet, off its stops) fills through the 0.8 mm
    damping orifice (C_d 0.65): dy/dt = C_d pi/4 d^2 sqrt(2 dp / rho) / V_x, with V_x the
    piston's swept volume, 3.5 x the 10 mm seat times the 2.5 mm lift; draining, the 2.5 mm
    free-flow check joins it."""
    from hydraulics.valves import pilot_piston_rate

    cv = HydraulicParams().pocv
    v_x = 3.5 * math.pi / 4 * 0.010**2 * 0.0025
    for dp, d2 in ((10e5, 0.8e-3**2), (-10e5, 0.8e-3**2 + 2.5e-3**2)):
        q = 0.65 * math.pi / 4 * d2 * math.sqrt(2 / RHO) * math.copysign(1, dp)
        q *= abs(dp) / (dp * dp + 0.2e5**2) ** 0.25
        rate = float(pilot_piston_rate(-0.05, 60e5, 22e5 + dp, 22e5, cv, RHO))
        assert rate == pytest.approx(q / v_x, rel=1e-6), dp


def test_accumulator_holds_its_gas_law_volume():
    """Above precharge the 0.5 L bladder (14 bar gauge) holds V_0 (1 - p_0 / p) of oil."""
    from hydraulics.charge import accumulator_oil_m3

    charge = HydraulicParams().charge
    for p in (18e5, 22e5, 30e5):
        expected = 0.5e-3 * (1 - (14e5 + P_ATM) / (p + P_ATM))
        assert float(accumulator_oil_m3(p, charge)) == pytest.approx(expected, rel=1e-3)
    assert float(accumulator_oil_m3(10e5, charge)) < 1e-8  # below precharge: empty


@pytest.mark.parametrize("air", [0.0, 0.005, 0.05])
def test_flow_work_is_the_integral_of_dp_over_the_density_ratio(air):
    """phi(p) = int_0^p dp' / r(p'): the oil's isothermal flow work, integrated here by
    quadrature of the density ratio's own law, with and without entrained air."""
    from scipy.integrate import quad

    from hydraulics.fluid import ATMOSPHERE_PA, FluidParams, flow_work_pa

    fluid = FluidParams(entrained_air_ratio=air)
    k = fluid.bulk_modulus_pa
    for p in (-0.5e5, 0.0, 2e5, 22e5, 100e5, 300e5):

        def inverse_ratio(q: float) -> float:  # 1 / r(q), r as DESIGN's mixture law
            return (math.exp(-q / k) + air * ATMOSPHERE_PA / (q + ATMOSPHERE_PA)) / (1.0 + air)

        want, _ = quad(inverse_ratio, 0.0, p, epsabs=1e-9, epsrel=1e-12)
        assert float(flow_work_pa(p, fluid)) == pytest.approx(want, rel=1e-10, abs=1e-9)
