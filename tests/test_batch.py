"""The fast circuit step and batched runs (issue 9): same physics, same bits as single runs."""

import dataclasses
import os
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hydraulics import circuit
from hydraulics.circuit import (
    N_STATES,
    HydraulicParams,
    cylinder_force,
    cylinder_force_kernel,
    cylinder_force_kernel_batch,
    derivatives,
    flows,
    linearly_implicit_step,
    linearly_implicit_step_fd,
    rhs_kernel,
    step_constants,
    step_kernel,
    step_kernel_batch,
    stored_oil_m3,
)
from skidsteer.machine.fleet import Fleet, compile_fleet
from skidsteer.machine.plant import Plant
from skidsteer.run import batch
from skidsteer.run.operator import JoystickProfile
from skidsteer.run.scenarios import Scenario
from skidsteer.run.simulation import simulate
from skidsteer.studies.evaluation import _run_and_score

# V_max, 1 bar, 1 bar, 1 bar, full lift, full lift, 1 bar of relief opening, 1 bar
SCALE = np.array([28e-6, 1e5, 1e5, 1e5, 1.0, 1.0, 1e5, 1e5])

STATES = st.tuples(
    st.floats(-28e-6, 28e-6),
    st.floats(-0.9e5, 250e5),
    st.floats(-0.9e5, 250e5),
    st.floats(0.5e5, 30e5),
    st.floats(-0.2, 1.2),
    st.floats(-0.2, 1.2),
    st.floats(0.0, 40e5),
    st.floats(0.0, 40e5),
)


@settings(max_examples=300, deadline=None)
@given(
    state=STATES,
    cmd=st.floats(-1.2, 1.2),
    x=st.floats(-0.05, 0.7),
    v=st.floats(-0.6, 0.6),
)
def test_kernel_right_hand_side_is_derivatives(state, cmd, x, v):
    """The kernel's rhs, whose forward difference is the step's Jacobian, is derivatives():
    the components' own functions, term for term (to rounding)."""
    p = HydraulicParams()
    s = np.array(state)
    f = derivatives(s, cmd * p.pump.displacement_max_m3, x, v, p)[1:]
    g = np.array(rhs_kernel(*s, x, v, step_constants(p)))
    # (relative to rounding: near a balance the net rate is a difference of large terms)
    scale = np.abs(f) + np.array([10.0, 10.0, 10.0, 1e-2, 1e-2, 10.0, 10.0])
    err = float(np.max(np.abs(g - f) / scale))
    assert err <= 1e-7, f"kernel rhs against derivatives(): measured {err:.3g}, limit 1e-7"


@settings(max_examples=300, deadline=None)
@given(
    state=st.tuples(
        st.floats(-28e-6, 28e-6),
        st.floats(-0.9e5, 250e5),
        st.floats(-0.9e5, 250e5),
        st.floats(15e5, 30e5),
        st.floats(-0.2, 1.2),
        st.floats(-0.2, 1.2),
        st.floats(0.0, 40e5),
        st.floats(0.0, 40e5),
    ),
    cmd=st.floats(-1.2, 1.2),
    x=st.floats(0.0, 0.63),
    v=st.floats(-0.6, 0.6),
)
def test_step_conserves_oil(state, cmd, x, v):
    """What the nodes gain in one step is what crossed the boundary at the step's end state
    (charge pump in, charge relief out): the step is taken in oil. From any line pressures,
    any pistons and any motion, with the charge line charged (15-30 bar); with it near empty
    (2 bar) and the lines emptying into it, the Newton steps stop at about 1e-6 of the step's
    oil."""
    p = HydraulicParams()
    s = np.array(state)
    h = 1e-3
    new = linearly_implicit_step(s, cmd * p.pump.displacement_max_m3, x, v, h, p)
    # (not where the vacuum guard stopped a pressure: that guard is the one non-conservative
    # act, against a linearised step overshooting vacuum from a state like no machine's)
    atm = 1.013e5
    assume(np.all(new[1:4] + atm > 1.001 * circuit.VACUUM_GUARD * (s[1:4] + atm)))
    x0, x1 = x - 0.5 * h * v, x + 0.5 * h * v  # the chambers' volumes over the step
    gained = float(stored_oil_m3(new, x1, p) - stored_oil_m3(s, x0, p))
    crossed = h * float(flows(new, p).boundary)
    q = flows(s, p)
    moved = h * (abs(float(q.pump_b_to_a)) + abs(float(q.pocv_l_to_a)) + abs(float(q.pocv_l_to_b)))
    moved += h * (abs(float(q.relief_a_to_l)) + abs(float(q.relief_b_to_l)))
    assert abs(gained - crossed) <= 1e-6 * (moved + abs(crossed)) + 1e-12  # 1 nL


def test_fast_step_integrates_the_same_equations_as_the_reference_step():
    """The step in oil and the textbook step in pressure (numpy derivatives(), dense solve)
    are two first-order schemes of one ODE: on a short step they agree to its O(h^2)."""
    p = HydraulicParams()
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(200):
        s = np.array([2e-5 * rng.uniform(-1, 1), 1e7, 2.2e6, 2.2e6, -0.05, 1.0, 0.0, 0.0])
        s[1:3] *= rng.uniform(0.5, 1.5, 2)
        s[6:] = rng.uniform(0.0, 5e5, 2)  # reliefs open, closing
        s[3] *= rng.uniform(0.9, 1.2)  # above the accumulator's precharge: its smooth part
        args = (p.pump.displacement_max_m3 * rng.uniform(-1, 1), rng.uniform(0, 0.6), 0.1, h)
        fast = linearly_implicit_step(s, *args, p)
        ref = linearly_implicit_step_fd(s, *args, p)
        change = np.abs(ref - s) / SCALE
        assert np.all(np.abs(fast - ref) / SCALE <= 1e-3 * change + 1e-9), (s, fast - ref)


def test_force_kernel_is_cylinder_force():
    p = HydraulicParams()
    c = step_constants(p)
    for pa, pb, v in [(1e7, 2e6, 0.1), (2e6, 8e6, -0.3), (3e6, 3e6, 0.0), (-9e4, 2e5, 1e-4)]:
        s = np.array([0.0, pa, pb, 2.2e6, -0.05, -0.05, 0.0, 0.0])
        expected = float(cylinder_force(s, v, p))
        assert cylinder_force_kernel(pa, pb, v, c) == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_batch_kernels_give_the_scalar_bits():
    p = HydraulicParams()
    c = step_constants(p)
    rng = np.random.default_rng(7)
    n = 400
    s = np.column_stack(
        [
            rng.uniform(-28e-6, 28e-6, n),
            rng.uniform(-0.95e5, 250e5, n),
            rng.uniform(-0.95e5, 250e5, n),
            rng.uniform(-0.95e5, 30e5, n),
            rng.uniform(-0.2, 1.2, n),
            rng.uniform(-0.2, 1.2, n),
            rng.uniform(0.0, 40e5, n),
            rng.uniform(0.0, 40e5, n),
        ]
    )
    cmd = rng.uniform(-30e-6, 30e-6, n)
    x = rng.uniform(-0.05, 0.7, n)
    v = rng.uniform(-0.6, 0.6, n)
    cols = step_kernel_batch(*(s[:, j].copy() for j in range(N_STATES)), cmd, x, v, 1e-3, c)
    arrays = np.stack(cols, axis=-1)
    scalars = np.array([step_kernel(*s[i], cmd[i], x[i], v[i], 1e-3, c) for i in range(n)])
    np.testing.assert_array_equal(arrays, scalars)
    force = cylinder_force_kernel_batch(s[:, 1].copy(), s[:, 2].copy(), v, c)
    one_by_one = [cylinder_force_kernel(s[i, 1], s[i, 2], v[i], c) for i in range(n)]
    np.testing.assert_array_equal(force, one_by_one)
    # linearly_implicit_step broadcasts over leading axes through the same arithmetic
    np.testing.assert_array_equal(
        linearly_implicit_step(s, cmd, x, v, 1e-3, p), scalars[:, :N_STATES]
    )


def _assert_same_run(b, s):
    """The batch's run is the single run, bit for bit: every signal, pose and energy."""
    assert list(b.boom) == list(s.boom)
    assert list(b.observer) == list(s.observer)
    for group_b, group_s in ((b.boom, s.boom), (b.observer, s.observer)):
        for key, ref in group_s.items():
            np.testing.assert_array_equal(group_b[key], ref, err_msg=key)
    np.testing.assert_array_equal(b.tf_t_s, s.tf_t_s)
    np.testing.assert_array_equal(b.tf_pos, s.tf_pos)
    np.testing.assert_array_equal(b.tf_quat_wxyz, s.tf_quat_wxyz)
    assert b.extra["energy_j"] == s.extra["energy_j"]
    assert b.extra["controller"] == s.extra["controller"]
    assert b.scenario == s.scenario and b.params == s.params and b.seed == s.seed
    sb, ss = b.summary(), s.summary()
    for key in ("wall_s", "real_time_factor", "energy_j"):
        sb.pop(key)
        ss.pop(key)
    assert sb == ss


@pytest.mark.parametrize(
    "scenario, payloads, overrides, seed, controller",
    [
        ("lower-fast", [0.0, 100.0, 840.0], {}, 0, None),
        ("raise-lower", [0.0, 600.0], {}, 0, None),
        ("lower-fast", [0.0, 300.0], {}, 0, "predictive"),
        (
            "lower-fast",
            [0.0, 50.0],
            {"sensors.pressure_noise_pa": 0.5e5, "sensors.command_noise": 0.03},
            [3, 4],
            None,
        ),
        (
            "hold",
            [0.0, 840.0],
            {"observer.scheduled": 1.0, "control.transport_delay_s": 0.01},
            0,
            None,
        ),
    ],
)
def test_batch_equals_the_single_runs(scenario, payloads, overrides, seed, controller):
    runs = batch.simulate_batch(scenario, payloads, overrides, seed, controller=controller)
    seeds = seed if isinstance(seed, list) else [seed] * len(payloads)
    for p, sd, b in zip(payloads, seeds, runs):
        s = simulate(scenario, payload_kg=p, overrides=overrides, seed=sd, controller=controller)
        _assert_same_run(b, s)
        assert b.mjcf_xml() == s.mjcf_xml()


def test_end_stops_stay_within_1e_9():
    """While machines sit on an end stop the fleet's constraint solve may round differently
    (the documented caveat, which warns): the empty and the rated machine stay within 1e-9."""
    sc = Scenario(
        "stops",
        "lift into the top stop, lower into the bottom stop",
        JoystickProfile.from_points(
            [[0, 0], [0.2, 0], [0.5, 1.0], [2.5, 1.0], [2.7, 0.0], [3.0, -1.0], [6.0, -1.0]]
        ),
        duration_s=6.5,
        start_fraction=0.6,
    )
    payloads = [0.0, 840.0]
    with pytest.warns(batch.BatchEndStopWarning, match="reached an end stop"):
        runs = batch.simulate_batch(sc, payloads)
    for p, b in zip(payloads, runs):
        s = simulate(sc, payload_kg=p)
        x = s.boom["x_m"]
        assert np.any(x >= s.params.hydraulics.cylinder.stroke_m) and np.any(x <= 0.0)
        for key, ref in s.boom.items():
            scale = max(float(np.max(np.abs(ref))), 1e-300)
            assert float(np.max(np.abs(b.boom[key] - ref))) <= 1e-9 * scale, key


def test_chunks_on_an_executor_give_the_same_runs():
    payloads = [0.0, 200.0, 400.0]
    whole = batch.simulate_batch("hold", payloads)
    with ThreadPoolExecutor(2) as ex:
        split = batch.simulate_batch("hold", payloads, executor=ex, chunks=2)
    assert [r.payload_kg for r in split] == payloads
    for a, b in zip(split, whole):
        for key in a.boom:
            np.testing.assert_array_equal(a.boom[key], b.boom[key])


def test_batched_sweep_returns_the_sweep_results():
    payloads = [0.0, 400.0]
    got = batch.sweep("lower-fast", payloads)
    for r, p in zip(got, payloads):
        ref = _run_and_score(("lower-fast", p, {}, 0))
        assert r["payload_kg"] == ref["payload_kg"]
        assert r["score"] == ref["score"]
        assert r["summary"]["quadrant_switches"] == ref["summary"]["quadrant_switches"]


def test_fleet_machines_are_the_single_models():
    """Each machine's rows of the combined model are its own Plant model's (masses, inertias,
    kinematics, joints, tendons, the hydraulic actuators and their activations)."""
    payloads = [0.0, 333.0, 1680.0]
    fleet = Fleet(payloads, 1e-3)
    m = fleet.model
    for i, p in enumerate(payloads):
        s = Plant(p, timestep_s=1e-3).model
        bodies = slice(1 + i * (s.nbody - 1), 1 + (i + 1) * (s.nbody - 1))
        for name in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos"):
            np.testing.assert_array_equal(getattr(m, name)[bodies], getattr(s, name)[1:], name)
        for name in ("jnt_range", "dof_damping", "dof_armature", "tendon_range", "site_pos"):
            a = getattr(s, name)
            np.testing.assert_array_equal(getattr(m, name)[i * len(a) : (i + 1) * len(a)], a)
        for name in (
            "actuator_gainprm",
            "actuator_biasprm",
            "actuator_gear",
            "actuator_dyntype",
            "actuator_biastype",
            "actuator_actnum",
        ):
            a = getattr(s, name)
            np.testing.assert_array_equal(getattr(m, name)[i * len(a) : (i + 1) * len(a)], a)
    assert m.na == len(payloads) * s.na
    for name in ("timestep", "integrator", "solver", "iterations", "tolerance", "disableflags"):
        assert getattr(m.opt, name) == getattr(s.opt, name), name


@pytest.mark.parametrize(
    "payloads", [[0.0, 333.0, 1680.0, 12.5], np.linspace(0.0, 1680.0, 37).tolist()]
)
def test_fleet_from_the_template_is_the_compiled_fleet(payloads):
    """A Fleet is a copy of a cached empty fleet with the payloads set and mj_setConst: every
    array and statistic of its model equals compiling that fleet from specs."""
    got = Fleet(payloads, 1e-3).model
    ref = compile_fleet(payloads, 1e-3)
    compared = 0
    for name in dir(ref):
        value = getattr(ref, name, None)
        if name.startswith("_") or not isinstance(value, np.ndarray):
            continue
        np.testing.assert_array_equal(getattr(got, name), value, err_msg=name)
        compared += 1
    assert compared > 100
    for name in ("timestep", "integrator", "gravity", "disableflags"):
        np.testing.assert_array_equal(getattr(got.opt, name), getattr(ref.opt, name))
    for name in ("meaninertia", "meanmass", "meansize", "extent", "center"):
        np.testing.assert_array_equal(getattr(got.stat, name), getattr(ref.stat, name), name)


def test_bad_batch_input():
    assert batch.simulate_batch("hold", []) == []
    with pytest.raises(ValueError, match="seeds"):
        batch.simulate_batch("hold", [0.0, 1.0], seed=[1])
    with pytest.raises(ValueError, match="seed"):
        batch.simulate_batch("hold", [0.0], seed=[-1])
    with pytest.raises(ValueError, match="payload_kg"):
        batch.simulate_batch("hold", [0.0, 5000.0])
    with pytest.raises(ValueError, match="threads=0 must be a positive integer"):
        batch.simulate_batch("hold", [0.0], threads=0)
    with pytest.raises(ValueError, match="threads=2 needs the compiled callbacks"):
        batch.simulate_batch("hold", [0.0, 1.0], {"simulation.native": 0.0}, threads=2)


def test_threads_give_the_same_runs():
    """Parts of the fleet on threads: the same bits as one fleet on one thread."""
    payloads = [0.0, 150.0, 300.0, 840.0]
    one = batch.simulate_batch("lower-fast", payloads, threads=1)
    three = batch.simulate_batch("lower-fast", payloads, threads=3)
    for a, b in zip(one, three):
        assert a.payload_kg == b.payload_kg
        for key in a.boom:
            np.testing.assert_array_equal(a.boom[key], b.boom[key], err_msg=key)
        for key in a.observer:
            np.testing.assert_array_equal(a.observer[key], b.observer[key], err_msg=key)
    assert batch.default_threads(1) == 1
    assert batch.default_threads(10_000) == (os.cpu_count() or 1)


def test_batch_plant_overrides_equal_the_single_runs():
    """A model error in the machines only (the observer nominal): batch and simulate agree
    bit for bit, and the truth moves while the observer's design does not."""
    plant = {"hydraulics.bulk_modulus_pa": 0.96e9, "hydraulics.friction.coulomb_n": 1950.0}
    payloads = [0.0, 150.0]
    runs = batch.simulate_batch("lower-fast", payloads, plant_overrides=plant)
    nominal = batch.simulate_batch("lower-fast", payloads)
    for p, r, n in zip(payloads, runs, nominal):
        s = simulate("lower-fast", payload_kg=p, plant_overrides=plant)
        for key in s.boom:
            np.testing.assert_array_equal(r.boom[key], s.boom[key], err_msg=key)
        for key in s.observer:
            np.testing.assert_array_equal(r.observer[key], s.observer[key], err_msg=key)
        assert r.extra["plant_overrides"] == dict(sorted(plant.items()))
        assert r.params == n.params
        assert not np.array_equal(r.boom["dp_pa"], n.boom["dp_pa"])


def test_batch_on_the_python_callbacks_gives_the_same_bits():
    """simulation.native=0: one Python-callback actuator per machine of the fleet (the
    dispatcher routes by actuator id), bit-identical to the compiled fleet and single runs."""
    payloads = [0.0, 500.0]
    python = batch.simulate_batch("lower-fast", payloads, {"simulation.native": 0.0})
    compiled = batch.simulate_batch("lower-fast", payloads)
    for p, a, b in zip(payloads, python, compiled):
        for key in b.boom:
            np.testing.assert_array_equal(a.boom[key], b.boom[key], err_msg=key)
        s = simulate("lower-fast", payload_kg=p)
        np.testing.assert_array_equal(b.boom["dp_pa"], s.boom["dp_pa"])


def test_one_plant_per_machine_equals_the_single_runs():
    """Monte-Carlo over the plant in one batch: each machine its own hydraulics.* overrides
    (two share one set), each run the single run with those overrides, bit for bit."""
    plants = [
        {"hydraulics.bulk_modulus_pa": 0.96e9},
        {},
        {"hydraulics.friction.coulomb_n": 1950.0, "hydraulics.friction.breakaway_n": 2600.0},
        {"hydraulics.bulk_modulus_pa": 0.96e9},
    ]
    payloads = [0.0, 150.0, 300.0, 840.0]
    runs = batch.simulate_batch("lower-fast", payloads, plant_overrides=plants, threads=2)
    for p, plant, r in zip(payloads, plants, runs):
        s = simulate("lower-fast", payload_kg=p, plant_overrides=plant)
        _assert_same_run(r, s)
        assert r.extra.get("plant_overrides", {}) == s.extra.get("plant_overrides", {})
    with pytest.raises(ValueError, match="got 1 plant_overrides for 2 payloads"):
        batch.simulate_batch("hold", [0.0, 1.0], plant_overrides=[{}])
    with pytest.raises(ValueError, match="only hydraulics"):
        batch.simulate_batch("hold", [0.0], plant_overrides=[{"observer.horizon_steps": 3.0}])


def _lowering(name: str, depth: float, ramp_s: float) -> Scenario:
    return Scenario(
        name,
        f"lower at {depth:g} of full speed, {ramp_s:g} s ramp",
        JoystickProfile.from_points(
            [[0.0, 0.0], [0.3, 0.0], [0.3 + ramp_s, -depth], [1.6, -depth], [1.9, 0.0]]
        ),
        duration_s=2.2,
        start_fraction=0.9,
    )


@pytest.mark.parametrize("controller", [None, "predictive"])
def test_one_command_per_machine_equals_the_single_runs(controller):
    """Commands swept in one batch: each machine its own joystick profile (one repeated),
    each run the single run of its scenario, bit for bit."""
    scenarios = [
        _lowering("fast", 1.0, 0.2),
        _lowering("half", 0.5, 0.5),
        _lowering("fast", 1.0, 0.2),
        _lowering("slow-ramp", 0.8, 1.0),
    ]
    payloads = [0.0, 100.0, 400.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", batch.BatchEndStopWarning)  # clear of the stops
        runs = batch.simulate_batch(scenarios, payloads, controller=controller, threads=2)
    for sc, p, r in zip(scenarios, payloads, runs):
        s = simulate(sc, payload_kg=p, controller=controller)
        _assert_same_run(r, s)
        assert r.scenario.name == sc.name
    assert not np.array_equal(runs[0].boom["operator_cmd"], runs[1].boom["operator_cmd"])


def test_scenarios_of_a_batch_share_the_clock():
    longer = dataclasses.replace(_lowering("long", 1.0, 0.2), duration_s=4.0)
    with pytest.raises(ValueError, match="'long': duration_s=4.0 differs from 'fast'"):
        batch.simulate_batch([_lowering("fast", 1.0, 0.2), longer], [0.0, 0.0])
    with pytest.raises(ValueError, match="got 1 scenarios for 2 payloads"):
        batch.simulate_batch([_lowering("fast", 1.0, 0.2)], [0.0, 0.0])
