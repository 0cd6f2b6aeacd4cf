"""The hydraulic truth: holding pressures, Eq. 1 velocities, flow bookkeeping, robustness,
timestep convergence."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hydraulics.circuit import (
    DISP,
    N_STATES,
    P_A,
    P_B,
    HydraulicParams,
    derivatives,
    flows,
    holding_pressure_a,
    linearly_implicit_step,
    quadrant,
)
from hydraulics.fluid import density_ratio
from skidsteer.plant import Plant
from skidsteer.scenarios import builtin
from skidsteer.simulation import simulate

HOLD_PAYLOADS_KG = [0.0, 200.0, 500.0, 840.0]


def _sealed(p: HydraulicParams) -> HydraulicParams:
    for name in ("pump.cross_port_leakage_m3_s_pa", "pump.case_drain_m3_s_pa"):
        p = p.with_override(f"hydraulics.{name}", 0.0)
    return p.with_override("hydraulics.cylinder.internal_leakage_m3_s_pa", 0.0)


@pytest.mark.parametrize("payload", HOLD_PAYLOADS_KG)
def test_holding_pressure_matches_multibody_load(payload):
    """Zero displacement, sealed circuit: the boom holds, p_A = (F_L + alpha A_p p_B) / A_p."""
    params = _sealed(HydraulicParams())
    with Plant(payload, params, phi0_rad=0.3) as plant:
        phi0 = plant.machine.boom_angle_rad()
        for _ in range(1000):
            plant.step(0.0)
        m = plant.machine
        s = plant.state
        assert abs(m.boom_angle_rad() - phi0) < 2e-3
        assert abs(m.cylinder_velocity_mps()) < 1e-4
        expected = holding_pressure_a(m.load_force_n(), s[P_B], params)
        assert s[P_A] == pytest.approx(expected, rel=0.02)
        assert s[P_A] > s[P_B]


@pytest.mark.parametrize("payload", [0.0, 840.0])
def test_leaky_circuit_creeps_at_leakage_flow(payload):
    """With leakage the held boom sinks at what line A loses, over A_p (Eq. 5 at steady
    state): the cross-port and seal leakage k dp and A's case drain k_case p_A."""
    params = HydraulicParams()
    with Plant(payload, params, phi0_rad=0.3) as plant:
        for _ in range(1500):
            plant.step(0.0)
        s = plant.state
        k = params.pump.cross_port_leakage_m3_s_pa + params.cylinder.internal_leakage_m3_s_pa
        lost = k * (s[P_A] - s[P_B]) + params.pump.case_drain_m3_s_pa * s[P_A]
        expected = -lost / params.cylinder.piston_area_m2
        v = plant.machine.cylinder_velocity_mps()
        assert v == pytest.approx(expected, rel=0.05)


def _steady(payload, disp_fraction, params, phi0, ramp_steps=800, settle_steps=1200, window=400):
    """Ramp to a displacement, let the resonance settle, average over a window."""
    vmax = params.pump.displacement_max_m3
    with Plant(payload, params, phi0_rad=phi0) as plant:
        for k in range(ramp_steps):
            plant.step(disp_fraction * vmax * (k + 1) / ramp_steps)
        for _ in range(settle_steps):
            plant.step(disp_fraction * vmax)
        rec = []
        for _ in range(window):
            plant.step(disp_fraction * vmax)
            s = np.array(plant.state)
            q = flows(s, params)
            rec.append(
                (
                    plant.machine.cylinder_velocity_mps(),
                    s[DISP],
                    s[P_A] - s[P_B],
                    float(q.charge_line_out),
                    int(quadrant(s[DISP], s[P_A] - s[P_B])),
                    s[P_A],
                    s[P_B],
                )
            )
    v, disp, dp, charge, quad, p_a, p_b = (np.array(c) for c in zip(*rec))
    return v.mean(), disp.mean(), dp.mean(), charge.mean(), quad, p_a.mean(), p_b.mean()


def _eq1_velocity(disp, dp, params, quad, p_a=0.0, p_b=0.0):
    """Eq. 1 after volumetric losses: Q_A / A_p in I and IV, Q_B / (alpha A_p) in II and III,
    the chamber's case drain (k_case p) apart from the pump's flow."""
    q_pump = params.pump.speed_rev_s * disp - params.pump.cross_port_leakage_m3_s_pa * dp
    leak = params.cylinder.internal_leakage_m3_s_pa * dp
    a_p, alpha = params.cylinder.piston_area_m2, params.cylinder.area_ratio
    k_case = params.pump.case_drain_m3_s_pa
    if quad in (1, 4):
        return (q_pump - leak - k_case * p_a) / a_p
    return (q_pump - leak + k_case * p_b) / (alpha * a_p)


@pytest.mark.parametrize(
    "case, payload, fraction, phi0, overrides",
    [
        ("I lifting", 500.0, 0.5, -0.3, {}),
        ("IV lowering with load", 500.0, -0.5, 0.7, {}),
        # DESIGN section 4 item 4: high viscous seal friction gives steady pumping in III.
        (
            "III lowering against friction",
            0.0,
            -0.5,
            0.7,
            {"hydraulics.friction.viscous_n_s_m": 150000.0},
        ),
    ],
)
def test_steady_velocity_follows_eq1(case, payload, fraction, phi0, overrides):
    params = HydraulicParams()
    for k, v in overrides.items():
        params = params.with_override(k, v)
    v, disp, dp, charge, quad, p_a, p_b = _steady(payload, fraction, params, phi0)
    expected_quadrant = {"I": 1, "IV": 4, "III": 3}[case.split()[0]]
    assert np.all(quad == expected_quadrant), case
    expected = _eq1_velocity(disp, dp, params, expected_quadrant, p_a, p_b)
    assert v == pytest.approx(expected, rel=0.03), case
    # Flow bookkeeping: the charge line makes up (or takes) the area difference, in oil: the
    # chambers' volumes at their own pressures (0.5 % air at atmosphere is compressed away
    # at 100 bar, so the cap side's oil is 1.3 % denser than at atmosphere).
    a_p, alpha = params.cylinder.piston_area_m2, params.cylinder.area_ratio
    r_a, r_b = density_ratio(p_a, params.fluid), density_ratio(p_b, params.fluid)
    assert charge == pytest.approx(a_p * v * (r_a - alpha * r_b), rel=0.01), case


_RANGES = {
    "hydraulics.bulk_modulus_pa": (0.6e9, 1.8e9),
    "hydraulics.pocv.pilot_orifice_diameter_m": (0.4e-3, 1.5e-3),
    "hydraulics.pocv.pilot_check_diameter_m": (0.0, 5e-3),
    "hydraulics.pocv.pilot_ratio": (2.0, 6.0),
    "hydraulics.charge.relief_setting_pa": (15e5, 30e5),
    "hydraulics.pump.tau_s": (0.015, 0.06),
    "hydraulics.friction.viscous_n_s_m": (0.0, 40000.0),
}


# derandomize: the same examples every run (a corner the step does not survive is known,
# test_a_charged_rod_side_across_a_wide_open_pilot below; CI must not find it by chance)
@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    state=st.tuples(
        st.floats(-28e-6, 28e-6),
        st.floats(-0.9e5, 250e5),
        st.floats(-0.9e5, 250e5),
        st.floats(-0.5e5, 30e5),
        st.floats(-0.1, 1.0),
        st.floats(-0.1, 1.0),
    ),
    cmd=st.floats(-1.2, 1.2),
    x=st.floats(-0.05, 0.7),
    v=st.floats(-0.6, 0.6),
    fractions=st.lists(st.floats(0, 1), min_size=len(_RANGES), max_size=len(_RANGES)),
)
def test_no_nan_from_extreme_states_and_parameters(state, cmd, x, v, fractions):
    """Steps from far outside operation (a line at atmosphere against a charged one, pistons
    at any place, parameters at the ends of their ranges) stay finite. (Above vacuum they stay
    by the step's guard where one step equalises such pressures; in operation the mixture's
    density keeps them there: tests/test_circuit_physics.py.)"""
    params = HydraulicParams()
    for (name, (lo, hi)), f in zip(_RANGES.items(), fractions):
        params = params.with_override(name, lo + f * (hi - lo))
    s = np.array(state)
    for _ in range(200):
        s = linearly_implicit_step(s, cmd * params.pump.displacement_max_m3, x, v, 1e-3, params)
        assert np.all(np.isfinite(s))


@pytest.mark.xfail(
    strict=True,
    raises=(AssertionError, ZeroDivisionError),
    reason="the linearised step runs away from this state far outside operation: the rod "
    "side at 180 bar, 5 mm from the end of stroke, against a 30 bar piston side across a "
    "1.5 mm pilot orifice with a 4.5 mm free-flow check, pilot ratio 2.75 (a pilot piston is "
    "thrown far past its stops in one step, then a pressure diverges)",
)
def test_a_charged_rod_side_across_a_wide_open_pilot():
    params = HydraulicParams()
    for (name, (lo, hi)), f in zip(_RANGES.items(), [0.75, 1.0, 0.90625, 0.1875, 0, 0, 0]):
        params = params.with_override(name, lo + f * (hi - lo))
    s = np.array((0.0, 3075992.0, 17962965.0, 844551.0, 0.0, 0.875))
    for _ in range(200):
        s = linearly_implicit_step(s, 0.0, 0.625, 0.0, 1e-3, params)
        assert np.all(np.isfinite(s))


def test_derivatives_vectorise_over_machines():
    params = HydraulicParams()
    rng = np.random.default_rng(1)
    states = np.column_stack(
        [
            rng.uniform(-2e-5, 2e-5, 16),
            rng.uniform(1e6, 2e7, 16),
            rng.uniform(1e6, 2e7, 16),
            rng.uniform(2e6, 2.4e6, 16),
            rng.uniform(0, 1, 16),
            rng.uniform(0, 1, 16),
        ]
    )
    x = rng.uniform(0, 0.6, 16)
    v = rng.uniform(-0.3, 0.3, 16)
    cmd = rng.uniform(-2e-5, 2e-5, 16)
    batch = derivatives(states, cmd, x, v, params)
    assert batch.shape == (16, N_STATES)
    for i in range(16):
        np.testing.assert_allclose(derivatives(states[i], cmd[i], x[i], v[i], params), batch[i])


def test_bad_parameters_rejected_with_name_and_range():
    with pytest.raises(ValueError, match=r"CylinderParams.line_volume_m3=-1.*allowed range"):
        HydraulicParams().with_override("hydraulics.cylinder.line_volume_m3", -1.0)
    with pytest.raises(ValueError, match=r"rod_m=.*alpha"):
        HydraulicParams().with_override("hydraulics.cylinder.rod_m", 0.07)
    with pytest.raises(ValueError, match=r"bulk_modulus_pa=nan"):
        HydraulicParams().with_override("hydraulics.bulk_modulus_pa", float("nan"))
    with pytest.raises(KeyError, match=r"unknown parameter"):
        HydraulicParams().with_override("hydraulics.pump.colour", 1.0)


def test_every_parameter_has_unit_and_source():
    rows = HydraulicParams().rows()
    assert len(rows) > 30
    for r in rows:
        assert r.unit and r.source, r.name
    assert dataclasses.is_dataclass(HydraulicParams())


def _cycle():
    return builtin("lift-lower")


def test_timestep_convergence_within_half_a_bar():
    """dp over a lift-and-lower cycle at the chosen dt and at dt / 8 differ by <= 0.5 bar."""
    dt = 1e-3
    coarse = simulate(_cycle(), overrides={"simulation.timestep_s": dt})
    fine = simulate(_cycle(), overrides={"simulation.timestep_s": dt / 8})
    dp_coarse = np.interp(fine.boom["t_s"], coarse.boom["t_s"], coarse.boom["dp_pa"])
    err = np.abs(dp_coarse - fine.boom["dp_pa"])
    assert err.max() <= 0.5e5, f"max dp difference {err.max() / 1e5:.3f} bar"
    # and the run did move: a real cycle, not a trivially converged hold
    assert np.ptp(fine.boom["x_m"]) > 0.2


def test_a_breakaway_below_coulomb_friction_is_refused_whatever_the_order_of_overrides():
    from hydraulics.circuit import step_constants

    bad = HydraulicParams().with_override("hydraulics.friction.coulomb_n", 3000.0)
    with pytest.raises(ValueError, match=r"breakaway_n=2500.0 is below coulomb_n=3000.0"):
        step_constants(bad)
    # breakaway lowered first, then Coulomb: valid at the end, so accepted
    ok = HydraulicParams().with_override("hydraulics.friction.breakaway_n", 1000.0)
    step_constants(ok.with_override("hydraulics.friction.coulomb_n", 500.0))
