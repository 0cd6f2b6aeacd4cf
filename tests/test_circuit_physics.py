"""The circuit a fluid-power engineer accepts: oil conserved, a charge supply that covers the
make-up flow, check valves whose opening follows from their forces, a converged limit cycle."""

import math

import numpy as np
import pytest

from hydraulics.charge import sized_charge_displacement_m3
from hydraulics.circuit import P_A, P_B, P_L, S_A, S_B, HydraulicParams, flows
from hydraulics.fluid import ATMOSPHERE_PA, effective_bulk_modulus
from hydraulics.valves import check_lift, check_valve_static_opening, open_fraction, poppet_lift
from skidsteer.run.energy import oil_balance
from skidsteer.run.scenarios import names
from skidsteer.run.simulation import simulate

PARAMS = HydraulicParams()
CV = PARAMS.pocv
P_L0 = 22e5  # charge relief setting (DESIGN section 4)
CRACK, SPAN, PILOT_RATIO = 1e5, 2e5, 3.5  # the valve's data: cracking, spring span, pilot ratio


def _balance(run, params=PARAMS):
    return oil_balance(run.boom["t_s"], run.extra["circuit_state"], run.boom["x_m"], params)


# -- oil balance ------------------------------------------------------------------------------
@pytest.mark.parametrize("payload", [0.0, 420.0, 840.0])
@pytest.mark.parametrize("scenario", names())
def test_oil_balance_closes_in_every_scenario(scenario, payload):
    """Change in oil held (chambers, lines, charge line, accumulator) equals what crossed the
    boundary (charge pump in, charge relief out) within 1e-4 of the oil the pump moved."""
    ob = _balance(simulate(scenario, payload_kg=payload))
    scale = max(ob["moved_m3"], 1e-4)  # hold moves none: judged against 0.1 L
    assert abs(ob["error_m3"]) <= 1e-4 * scale, ob


def test_oil_balance_closes_while_cavitating():
    """Half the charge pump cannot make up a full-speed raise: the rod side falls towards
    vacuum, and the oil still balances (the pump delivers only what its inlet holds)."""
    halved = PARAMS.charge.pump_displacement_m3 / 2
    key = "hydraulics.charge.pump_displacement_m3"
    run = simulate("raise-lower", payload_kg=0.0, overrides={key: halved})
    params = PARAMS.with_override(key, halved)
    low = np.minimum(run.boom["p_a_pa"], run.boom["p_b_pa"])
    assert low.min() < -0.5e5  # below half an atmosphere absolute: cavitating
    assert np.all(low + ATMOSPHERE_PA > 0.0)  # and never through vacuum
    ob = _balance(run, params)
    assert abs(ob["error_m3"]) <= 1e-4 * ob["moved_m3"], ob


def test_a_pump_at_vacuum_delivers_only_what_its_inlet_holds():
    """Oil delivered = r(p_inlet) n V, r from the mixture's closed form written here: liquid
    of 1.2 GPa carrying 0.5 % air at atmosphere, compressed isothermally."""
    n_v = 2800.0 / 60.0 * 28e-6  # 2800 rpm, 28 cm^3/rev
    for p_b in [22e5, 0.0, -0.9e5, -1.0e5, -1.0125e5]:
        p_abs = p_b + 1.013e5
        r = 1.005 / (np.exp(-p_b / 1.2e9) + 0.005 * 1.013e5 / p_abs)
        s = np.array([28e-6, 50e5, p_b, P_L0, -0.05, -0.05, 0.0, 0.0])
        assert float(flows(s, PARAMS).pump_b_to_a) == pytest.approx(r * n_v, rel=1e-9)
    # at 0.013 bar absolute the air is 39 % of the inlet's volume, at 50 Pa 83 %
    assert (
        float(flows(np.array([28e-6, 50e5, -1.0e5, P_L0, 0, 0, 0, 0]), PARAMS).pump_b_to_a)
        < 0.75 * n_v
    )


def test_mixture_is_the_liquid_at_pressure_and_soft_near_vacuum():
    """Simscape's isothermal liquid: K_eff = K_l well above atmosphere, -> 0 at vacuum."""
    for p in (200e5, 22e5, 0.0, -0.9e5):  # the closed form, 1.2 GPa liquid, 0.5 % air
        p_abs = p + 1.013e5
        e, gas = math.exp(-p / 1.2e9), 0.005 * 1.013e5 / p_abs
        k_eff = (e + gas) / (e / 1.2e9 + gas / p_abs)
        assert float(effective_bulk_modulus(p, PARAMS.fluid)) == pytest.approx(k_eff, rel=1e-9)
    assert effective_bulk_modulus(200e5, PARAMS.fluid) == pytest.approx(1.2e9, rel=0.01)
    # at atmosphere the air dominates: K ~ p_abs / alpha_g
    k_atm = float(effective_bulk_modulus(0.0, PARAMS.fluid))
    assert k_atm == pytest.approx(1.013e5 / 0.005, rel=0.1)
    assert effective_bulk_modulus(-1.0e5, PARAMS.fluid) < 0.02 * k_atm


# -- charge supply ----------------------------------------------------------------------------
def test_charge_pump_is_sized_for_the_make_up_flow():
    """(1 - alpha) Q_max of a full-speed raise, with the 25 % margin of the sizing rule:
    alpha = 1 - (38.1 / 63.5)^2, 28 cm^3/rev at 2800 rpm."""
    alpha = 1.0 - (38.1 / 63.5) ** 2
    make_up = (1.0 - alpha) * 28e-6 * 2800 / 60  # 28.2 L/min
    charge = PARAMS.charge.pump_displacement_m3 * 2800 / 60
    assert charge >= 1.2 * make_up
    assert sized_charge_displacement_m3(28e-6, alpha) == pytest.approx(0.36 * 28e-6 * 1.25)


@pytest.mark.parametrize("payload", [0.0, 210.0, 420.0, 630.0, 840.0])
def test_no_scenario_takes_the_low_side_below_15_bar(payload):
    for scenario in names():
        b = simulate(scenario, payload_kg=payload).boom
        low = np.minimum(b["p_a_pa"], b["p_b_pa"])
        assert low.min() >= 15e5, (scenario, low.min() / 1e5)


# -- the check valve as a valve ---------------------------------------------------------------
def _open(p_line, p_pilot, p_charge=P_L0):
    return float(check_valve_static_opening(p_line, p_pilot, p_charge, CV)[1])


def test_check_function_opens_at_its_cracking_pressure():
    crack = CRACK
    for factor, is_open in [(0.95, False), (1.05, True), (0.5, False), (2.0, True)]:
        opening = _open(P_L0 - factor * crack, P_L0)  # pilot at charge pressure: no pilot force
        assert (opening > 0.01) == is_open, (factor, opening)
    assert _open(P_L0 - 0.95 * crack, P_L0) < 0.005
    # fully open once the seat pressure has compressed the spring
    assert _open(P_L0 - crack - 1.1 * SPAN, P_L0) > 0.99


@pytest.mark.parametrize("line_above_charge_pa", [20e5, 50e5, 150e5])
def test_pilot_opens_at_the_pilot_ratio(line_above_charge_pa):
    """Against a line above charge pressure, the pilot lifts the poppet once
    k (p_pilot - p_L) exceeds (p_line - p_L) + p_cr."""
    p_line = P_L0 + line_above_charge_pa
    threshold = (line_above_charge_pa + CRACK) / PILOT_RATIO
    assert _open(p_line, P_L0 + 0.95 * threshold) < 0.01
    assert _open(p_line, P_L0 + 1.05 * threshold) > 0.01


def _episodes(opening, threshold=0.01):
    """(start, end) index pairs where ``opening`` exceeds ``threshold``."""
    on = np.concatenate([[False], opening > threshold, [False]])
    edges = np.flatnonzero(np.diff(on.astype(int)))
    return list(zip(edges[::2], edges[1::2]))


@pytest.fixture(scope="module")
def empty_fast_lowering():
    return simulate("lower-fast", payload_kg=0.0)


def test_valves_pass_reverse_flow_only_while_closing(empty_fast_lowering):
    """Flow through a valve whose own balance says closed is its closing transient only: per
    opening, under 30 % of what it passed while its balance said open (typically 7-10 %:
    the poppet closes in a few ms, but at the switch both lines sit near p_L, so the closing
    force is small while the pump's full flow still passes; on the tyres the opening at the
    lowering's stop, t = 2.2 s, passes 25 %)."""
    run = empty_fast_lowering
    s = run.extra["circuit_state"]
    t = run.boom["t_s"]
    q = flows(s, PARAMS)
    dt = np.diff(t, append=t[-1] + (t[1] - t[0]))
    checked = 0
    for piston, line, pilot, flow in [
        (S_A, P_A, P_B, q.pocv_l_to_a),
        (S_B, P_B, P_A, q.pocv_l_to_b),
    ]:
        _, static = check_valve_static_opening(s[:, line], s[:, pilot], s[:, P_L], CV)
        actual = open_fraction(poppet_lift(s[:, piston], check_lift(s[:, line], s[:, P_L], CV), CV))
        for a, b in _episodes(actual):
            vol = np.abs(flow[a:b]) * dt[a:b]
            closed = static[a:b] < 0.01
            forward, reverse = vol[~closed].sum(), vol[closed].sum()
            if forward > 1e-6:  # openings that passed more than 1 mL
                checked += 1
                assert reverse <= 0.3 * forward, (t[a], reverse, forward)
    assert checked >= 10  # the cycle opens each valve many times


def test_both_valves_are_open_only_around_the_switches(empty_fast_lowering):
    """Cross-piloted valves are both open only while one closes as the other opens, around
    each III<->IV switch (the lag model had both open for 0.8 s of this run)."""
    run = empty_fast_lowering
    s = run.extra["circuit_state"]

    def opening(piston, line):
        return open_fraction(poppet_lift(s[:, piston], check_lift(s[:, line], s[:, P_L], CV), CV))

    both = (opening(S_A, P_A) > 0.1) & (opening(S_B, P_B) > 0.1)
    switches = run.quadrant_switches()
    assert both.sum() * 1e-3 < 0.2
    assert both.sum() < 8 * switches  # a few ms per switch


# -- the limit cycle --------------------------------------------------------------------------
def _cycle(run):
    b = run.boom
    q, t = b["quadrant"], b["t_s"]
    idx = np.flatnonzero((q[1:] != q[:-1]) & (q[1:] >= 3) & (q[:-1] >= 3)) + 1
    w = slice(idx[0], idx[-1] + 1)
    return {
        "switches": len(idx),
        "frequency_hz": (len(idx) / 2) / (t[idx[-1]] - t[idx[0]]),
        "dp_min_pa": b["dp_pa"][w].min(),
        "dp_max_pa": b["dp_pa"][w].max(),
    }


def test_limit_cycle_is_converged_at_the_default_timestep(empty_fast_lowering):
    """Switch count, cycle frequency and dp range at the default dt match dt / 4 within 5 %."""
    dt = empty_fast_lowering.params.simulation.timestep_s
    coarse = _cycle(empty_fast_lowering)
    fine = _cycle(
        simulate("lower-fast", payload_kg=0.0, overrides={"simulation.timestep_s": dt / 4})
    )
    for key in coarse:
        assert coarse[key] == pytest.approx(fine[key], rel=0.05), (key, coarse, fine)


def test_pilot_piston_rests_on_its_stops():
    """Its stroke: retracted 0.1 lift short of the poppet (pilot below p_L), and at full lift
    a stiff stop (100 bar moves it 13 um, 0.005 lift; 350 bar of pilot force here, within the
    stops' 0.01-lift rounding)."""
    y_back, _ = check_valve_static_opening(P_L0 + 50e5, P_L0 - 10e5, P_L0, CV)
    assert -0.1 - 0.02 < float(y_back) < -0.1 + 0.02  # the stop rounded over 0.01 lift
    y_full, opening = check_valve_static_opening(P_L0, P_L0 + 100e5, P_L0, CV)
    assert 1.0 < float(y_full) < 1.0 + 0.03 and float(opening) > 0.99
