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
from hydraulics.cylinder import chamber_volumes
from hydraulics.fluid import density_ratio, effective_bulk_modulus
from skidsteer.machine.plant import Plant
from skidsteer.run.scenarios import builtin
from skidsteer.run.simulation import simulate

HOLD_PAYLOADS_KG = [0.0, 200.0, 500.0, 840.0]


def _sealed(p: HydraulicParams) -> HydraulicParams:
    for name in ("pump.cross_port_leakage_m3_s_pa", "pump.case_drain_m3_s_pa"):
        p = p.with_override(f"hydraulics.{name}", 0.0)
    return p.with_override("hydraulics.cylinder.internal_leakage_m3_s_pa", 0.0)


def _frictionless(p: HydraulicParams) -> HydraulicParams:
    """Without the seal's Coulomb part: a sticking seal holds any force within its band."""
    return p.with_override("hydraulics.friction.coulomb_n", 0.0).with_override(
        "hydraulics.friction.breakaway_n", 0.0
    )


@pytest.mark.parametrize("payload", HOLD_PAYLOADS_KG)
def test_holding_pressure_matches_multibody_load(payload):
    """Zero displacement, sealed circuit, no Coulomb friction: the boom holds,
    p_A = (F_L + alpha A_p p_B) / A_p (averaged over two seconds: with no leakage and no
    Coulomb friction only the viscous seal damps the boom's ringing)."""
    params = _frictionless(_sealed(HydraulicParams()))
    rows = []
    with Plant(payload, params, phi0_rad=0.3) as plant:
        phi0 = plant.machine.boom_angle_rad()
        m = plant.machine
        for i in range(3000):
            plant.step(0.0)
            if i >= 1000:
                s = plant.state
                expected = holding_pressure_a(m.load_force_n(), s[P_B], params)
                rows.append((m.cylinder_velocity_mps(), s[P_A], expected, s[P_B]))
        assert abs(m.boom_angle_rad() - phi0) < 2e-3
    v, p_a, expected, p_b = np.mean(rows, axis=0)
    assert abs(v) < 1e-4
    assert p_a == pytest.approx(expected, rel=0.02)
    assert p_a > p_b


@pytest.mark.parametrize("payload", [0.0, 840.0])
def test_leaky_circuit_creeps_at_leakage_flow(payload):
    """With leakage the held boom sinks at what line A loses, over A_p (Eq. 5 at steady
    state): the cross-port and seal leakage k dp and A's case drain k_case p_A; averaged over
    two seconds, since the lightly damped boom rings about its creep."""
    params = HydraulicParams()
    k = params.pump.cross_port_leakage_m3_s_pa + params.cylinder.internal_leakage_m3_s_pa
    rows = []
    with Plant(payload, params, phi0_rad=0.3) as plant:
        for i in range(3000):
            plant.step(0.0)
            if i >= 1000:
                s = plant.state
                lost = k * (s[P_A] - s[P_B]) + params.pump.case_drain_m3_s_pa * s[P_A]
                rows.append((plant.machine.cylinder_velocity_mps(), lost))
    v, lost = np.mean(rows, axis=0)
    assert v == pytest.approx(-lost / params.cylinder.piston_area_m2, rel=0.05)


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
                    plant.actuator.piston(plant.data)[0],
                )
            )
    v, disp, dp, charge, quad, p_a, p_b, x = (np.array(c) for c in zip(*rec))
    t = 1e-3 * np.arange(window)
    # the chambers' pressures drift (the load changes with the boom's angle, the lightly
    # damped resonance settles): their compression is part of the flow
    rates = (np.polyfit(t, p_a, 1)[0], np.polyfit(t, p_b, 1)[0])
    means = (v.mean(), disp.mean(), dp.mean(), charge.mean(), quad, p_a.mean(), p_b.mean())
    return means + (x.mean(), rates)


def _eq1_velocity(disp, dp, params, quad, p_a, p_b, x, rates):
    """Eq. 1 after volumetric losses: Q_A / A_p in I and IV, Q_B / (alpha A_p) in II and III,
    the chamber's case drain (k_case p) apart from the pump's flow, and what the chamber
    takes up by compression, V dp/dt / K_eff."""
    q_pump = params.pump.speed_rev_s * disp - params.pump.cross_port_leakage_m3_s_pa * dp
    leak = params.cylinder.internal_leakage_m3_s_pa * dp
    a_p, alpha = params.cylinder.piston_area_m2, params.cylinder.area_ratio
    k_case = params.pump.case_drain_m3_s_pa
    vol_a, vol_b = chamber_volumes(x, params.cylinder)
    k_a, k_b = (effective_bulk_modulus(p, params.fluid) for p in (p_a, p_b))
    if quad in (1, 4):
        return (q_pump - leak - k_case * p_a - vol_a * rates[0] / k_a) / a_p
    return (q_pump - leak + k_case * p_b + vol_b * rates[1] / k_b) / (alpha * a_p)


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
    v, disp, dp, charge, quad, p_a, p_b, x, rates = _steady(payload, fraction, params, phi0)
    expected_quadrant = {"I": 1, "IV": 4, "III": 3}[case.split()[0]]
    assert np.all(quad == expected_quadrant), case
    expected = _eq1_velocity(disp, dp, params, expected_quadrant, p_a, p_b, x, rates)
    assert v == pytest.approx(expected, rel=0.03), case
    # Flow bookkeeping: the charge line makes up (or takes) the area difference, in oil: the
    # chambers' volumes at their own pressures (0.5 % air at atmosphere is compressed away
    # at 100 bar, so the cap side's oil is 1.3 % denser than at atmosphere).
    a_p, alpha = params.cylinder.piston_area_m2, params.cylinder.area_ratio
    r_a, r_b = density_ratio(p_a, params.fluid), density_ratio(p_b, params.fluid)
    # and the pump's case drain, which leaves the loop from both lines, and what the chambers
    # take up by compression (r V dp/dt / K_eff)
    drained = params.pump.case_drain_m3_s_pa * (p_a * r_a + p_b * r_b)
    vol_a, vol_b = chamber_volumes(x, params.cylinder)
    k_a, k_b = (effective_bulk_modulus(p, params.fluid) for p in (p_a, p_b))
    taken = r_a * vol_a * rates[0] / k_a + r_b * vol_b * rates[1] / k_b
    expected = a_p * v * (r_a - alpha * r_b) + drained + taken
    assert charge == pytest.approx(expected, rel=0.02), case


_RANGES = {
    "hydraulics.bulk_modulus_pa": (0.6e9, 1.8e9),
    "hydraulics.pocv.pilot_orifice_diameter_m": (0.4e-3, 1.5e-3),
    "hydraulics.pocv.pilot_check_diameter_m": (0.0, 5e-3),
    "hydraulics.pocv.pilot_ratio": (2.0, 6.0),
    "hydraulics.charge.relief_setting_pa": (15e5, 30e5),
    "hydraulics.pump.tau_s": (0.015, 0.06),
    "hydraulics.friction.viscous_n_s_m": (0.0, 40000.0),
}


# derandomize: the same examples every run (test_a_charged_rod_side_across_a_wide_open_pilot
# below is a corner an unrefined step did not survive)
@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    state=st.tuples(
        st.floats(-28e-6, 28e-6),
        st.floats(-0.9e5, 250e5),
        st.floats(-0.9e5, 250e5),
        st.floats(-0.5e5, 30e5),
        st.floats(-0.1, 1.0),
        st.floats(-0.1, 1.0),
        st.floats(0.0, 40e5),
        st.floats(0.0, 40e5),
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


def test_a_charged_rod_side_across_a_wide_open_pilot():
    """The rod side at 180 bar, 5 mm from the end of stroke, against a 30 bar piston side
    across a 1.5 mm pilot orifice with a 4.5 mm free-flow check, pilot ratio 2.75: the pilot
    piston is thrown onto its stop within a step, which the step takes again in substeps
    (a single linearised step threw it far past the stop and a pressure diverged)."""
    params = HydraulicParams()
    for (name, (lo, hi)), f in zip(_RANGES.items(), [0.75, 1.0, 0.90625, 0.1875, 0, 0, 0]):
        params = params.with_override(name, lo + f * (hi - lo))
    s = np.array((0.0, 3075992.0, 17962965.0, 844551.0, 0.0, 0.875, 0.0, 0.0))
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
            rng.uniform(0, 10e5, 16),
            rng.uniform(0, 10e5, 16),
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
